"""Determinism at scale: a golden set of 160 chunk meshes (5 seeds, far and near coordinates, both
layouts, both AO modes, both meshers) fetched over HTTP from two separate ``worldgen serve``
processes, and again from one of them after a restart, hash identically, equal the library's own
``World(seed).chunk_mesh`` and equal the SHA-256s pinned below.

The pins belong to (GENERATOR_VERSION, FORMAT_VERSION) = PINNED_VERSIONS: any change of output fails
this test until the generator or wire format version is bumped (which changes every ETag, so caches
stay correct) and the pins are regenerated with ``.venv/bin/python tests/test_determinism_http.py``.
The same check across two replicas of the compose stack and a swarm is in tests/test_docker_deploy.py.
"""

# ruff: noqa: E501  (the pinned hashes below are one per line)

from __future__ import annotations

import concurrent.futures
import hashlib
import random
import sys
from collections.abc import Iterator
from pathlib import Path
from urllib.parse import quote

import httpx
import pytest

from worldgen import World
from worldgen.seeds import seed_to_int
from worldgen.version import GENERATOR_VERSION
from worldgen.wire import FORMAT_VERSION

Entry = tuple[str, tuple[int, int, int], str, int, str]  # seed, coord, layout, ao, mesher

SEEDS = ["golden", "42", "-7", "hello world", "9223372036854775807"]


def golden_set() -> list[Entry]:
    """160 entries: per seed 24 chunks with the default options and 8 with other options."""
    rng = random.Random(20261214)
    entries: list[Entry] = []
    for seed in SEEDS:
        coords = [(0, 0, 0), (937_499, 0, -937_500), (-937_500, 31, 937_499), (5, -32, -5)]
        while len(coords) < 32:
            far = rng.random() < 0.25
            span = 937_500 if far else 40
            cx = rng.randrange(-span, span)
            cz = rng.randrange(-span, span)
            cy = rng.choice([-3, -2, -1, -1, 0, 0, 0, 1, 1, 2, 3, 5])
            coords.append((cx, cy, cz))
        for i, coord in enumerate(coords):
            if i < 24:
                entries.append((seed, coord, "compact", 4, "culled"))
            else:
                layout = "standard" if i % 2 else "compact"
                ao = 3 if i % 4 >= 2 else 4
                mesher = "greedy" if i % 3 else "culled"
                entries.append((seed, coord, layout, ao, mesher))
    return entries


def key(e: Entry) -> str:
    seed, (cx, cy, cz), layout, ao, mesher = e
    return f"{seed}/{cx}/{cy}/{cz}/{layout}/{ao}/{mesher}"


def library_hashes(entries: list[Entry]) -> dict[str, str]:
    worlds = {s: World(seed_to_int(s)) for s in SEEDS}
    return {
        key(e): hashlib.sha256(worlds[e[0]].chunk_mesh(*e[1], layout=e[2], ao=e[3], mesher=e[4])).hexdigest()
        for e in entries
    }


# fmt: off
PINNED_VERSIONS = (1, 1)
PINNED: dict[str, str] = {
    "golden/0/0/0/compact/4/culled": "c4935434c3fd835c73812d31a423aa03a47c2b185a766febcb26718b46d024db",
    "golden/937499/0/-937500/compact/4/culled": "42e1e06e1d41c7c77c3029cfd6bd8b633170a825287130b95396044444dc3b99",
    "golden/-937500/31/937499/compact/4/culled": "f5e44eb3bd16d4534af3c102ce04459af98a20b5bebf21f9e422ac3b2fcf6403",
    "golden/5/-32/-5/compact/4/culled": "43da01017af0282c60ba240b07c42a5826f51bc26a1b38d358cb66574640650f",
    "golden/-219948/-3/-785918/compact/4/culled": "e5f0d2bceba3585d1b37495b6e0c321ba71a4624d2f8afe3d82e641cfb8a7d75",
    "golden/499803/0/-766791/compact/4/culled": "226abb1c9adc4545df67651d5d8c5aa01ba508932d5474f91b9279e714a014f6",
    "golden/-33/-3/30/compact/4/culled": "dae63ef14ad02401cd328980698c9dbfb9bff08e5cb05492105244bf1e9338ed",
    "golden/-26/2/38/compact/4/culled": "1fecba9d61d55ced4018a7065672818faf4acfc40d5c548ee53ca8729da213d8",
    "golden/33/1/-36/compact/4/culled": "ba7cb3d3127fd1bb7fd785f8cbd517e2267f733757d3a6809f6c2ff93ca69587",
    "golden/-32/-2/-19/compact/4/culled": "4b8b838cee3571e4eb5e2779c4337d7ead7124d08287180059121142c8059e85",
    "golden/473490/1/708343/compact/4/culled": "beb7439b785d8f4bfc17c47450336078876ba305c43ed72ade41c533dc78a76a",
    "golden/-33/3/-13/compact/4/culled": "c78b187070c87dcfb17288c5cb245c4b5bbf66d756e61cf9651ab171134789be",
    "golden/395836/0/-706077/compact/4/culled": "d0b29de4ffccba42e4152704aba762f358cf44a1847c673c018aea7cd03e438a",
    "golden/38/-1/-13/compact/4/culled": "0e90be97d565b705487c01b4d6ec310111791c95d43955b4c037d62f8a71eee1",
    "golden/-3/0/-34/compact/4/culled": "ccab4936e9d10e19e7ca0f4eb44811fd15d6f5d8143e384840cd4c1f890d7f74",
    "golden/8/3/-14/compact/4/culled": "6c849a6e2f716a7625a7067be5859bce1d81f022755d61a608bb8f6304fe28f3",
    "golden/3/-1/39/compact/4/culled": "7d469193a63c72c3719cbfa5072815c7fe5054b452fd8fef9d8f6f5d2d113495",
    "golden/586170/1/533994/compact/4/culled": "7feed03539d8ab222881dbd6e5393295cdf6d5426a1605cb765e4a65141126d2",
    "golden/-25/0/29/compact/4/culled": "d9a93a79cca196e3e06d2aca67e5ef127851072a8617a0503da84eafe9728bae",
    "golden/6/2/4/compact/4/culled": "5bfcf99ee168b8189d72d63d104e3894019f8918e6fc1b0cb66334a827e41dbf",
    "golden/-33/5/-14/compact/4/culled": "e7ad7f06d5b1df03be5cd05586c6d53b04b0c05d02cda16e0ec05a78270462cf",
    "golden/3/0/-18/compact/4/culled": "5ff0daefc320107631c0de57cf754254d62a8c872ec5e0d745d0f6ca3f7256f8",
    "golden/-17/1/-40/compact/4/culled": "b4473ba5892a2cd70825449249ca205e019fe241bfb2ed7592ef4812f7708a7c",
    "golden/-7/3/35/compact/4/culled": "2d81b9124a943b343fbe320ab595ac14136058ab06f9507e0b10b15731f783e6",
    "golden/-11/5/-2/compact/4/culled": "3c2dab657685c2225d3be2f13a3ea0018c0eb10b3e1533f22e7d0df912dc79d0",
    "golden/-10/0/-29/standard/4/greedy": "1404ac62f4e3823f220ecffb391468367a0646a9e4947f53541de2eae92b3ee4",
    "golden/37/0/-7/compact/3/greedy": "6380c55a477732923758250cc921566590014812631d89acc5314a4916108cb7",
    "golden/-8/5/11/standard/3/culled": "72354957e4f32a980bab6be42f2661a20f6318d9d26229ac232c7b53202f1a66",
    "golden/12/1/-18/compact/4/greedy": "cfc3fa9f6d0aeb8776ecbe8c04bd701bf19766749d1337234726383c88e6b280",
    "golden/-37004/-3/-433236/standard/4/greedy": "92cb2e47844446b2eec424ad86c055d58f4739d24f86002cd347e527a44e852f",
    "golden/-2/-1/9/compact/3/culled": "2aaa6908d24b39c6aceab41a0b4aabe37fa42cacbfa02abadf74c48cee40aed3",
    "golden/-5/0/18/standard/3/greedy": "eb8c95b6b55543e6cf040bc3aa5bd29b9700e50034cc6830a9b82736c517cab7",
    "42/0/0/0/compact/4/culled": "e000361fd88445b3328495881999db38ddce2725c198c3b735049057b495f56d",
    "42/937499/0/-937500/compact/4/culled": "42e1e06e1d41c7c77c3029cfd6bd8b633170a825287130b95396044444dc3b99",
    "42/-937500/31/937499/compact/4/culled": "f5e44eb3bd16d4534af3c102ce04459af98a20b5bebf21f9e422ac3b2fcf6403",
    "42/5/-32/-5/compact/4/culled": "43da01017af0282c60ba240b07c42a5826f51bc26a1b38d358cb66574640650f",
    "42/33/0/37/compact/4/culled": "11a2fda20e99e0f05c1694fd76d106d171def9a3e7a1aeaa079b1c21125078ed",
    "42/-2/0/-8/compact/4/culled": "03fd2450970570a46d995f8a6a66098e34a12d325e74829c8f9b5ffe63a9bb90",
    "42/15/0/-25/compact/4/culled": "07019c754aa38cbb55c9ad1ef6bd1cfa8077176150303594e4f60bbe9a3ae5cb",
    "42/14/1/-20/compact/4/culled": "7509a941c3b1c98ad45de59887bed2b07040a8d20e71fc98c7b47776dcc63aa7",
    "42/-538867/1/529274/compact/4/culled": "61c75d009d95ca4e15563d481281a253e58b9a18a1c9e008f6873c71f1665b56",
    "42/-552552/5/474920/compact/4/culled": "a3522fa3e71969b8e61362534e1071267a22222bd4bbc4c331ba92156a754b0b",
    "42/-9/5/-9/compact/4/culled": "95176e4d92bd36d88c0355e79cf9e1f09898dbb863b3bf9a6e969391ed2dd066",
    "42/-13/-1/21/compact/4/culled": "bcbbcb84344a24755929c2ff00c427ebb4ce87d35a830073cffa57befe342afc",
    "42/-15/0/-20/compact/4/culled": "b6d747582df0383f9350919909f0fa524eaa51bf65a55d5cb47cb2d1cb188943",
    "42/-5/1/28/compact/4/culled": "9ba3fbf4d38532530a2e1029d5e5d550f8655ef1ea2567338c8814962a68fc6f",
    "42/25/-1/-8/compact/4/culled": "5c2b9884686b21fac2b891615f1ba9d559d0c8b7702a862e5d035fa20a37a61a",
    "42/-36/1/37/compact/4/culled": "7bc375a5dbb25efc0aaceb7fbddadf4ae7d727364fc86bbd0cffedb06ca655b0",
    "42/-38/-2/13/compact/4/culled": "34bf6c51f4ff27d98883394689799e8dc914369e2fb321c28de9053ccd69462e",
    "42/-26/1/-39/compact/4/culled": "fa5a4c3ead3ebcabebf43d7694fdc9960c28a8bc4a95d8472f1a09076f464f01",
    "42/-32/0/-23/compact/4/culled": "0259f0482a86b20097980550c9a2d2d92bdd407b24282c1a197d2752c4a85c81",
    "42/5/0/27/compact/4/culled": "ad9035d88114408bc63050c60757baa1e8821435cc83d2d1e4f0f4f5db188a4a",
    "42/-32/3/34/compact/4/culled": "c3c1a7240d228a1c7c82f31dd9d6b43c6f9e6e30cafb1618343146175854a333",
    "42/17/0/0/compact/4/culled": "17e05ebe26b253f4498b7faf365fa932c214ba197622cf8e54838e2d638f3da2",
    "42/22/-3/8/compact/4/culled": "a5af3eff8fe322f52d00c7436a39966cd7c037376b195fc7ca6aded267013c33",
    "42/33/5/15/compact/4/culled": "f80704f28674c387120d35166a54bed4485018c1df14cd43ab5474b9795aac8b",
    "42/-19/-1/29/compact/4/culled": "b6790d9cb2742b1ca93165ce230163378c11c97d9a12d72290f5e198fa38a90e",
    "42/-10/0/-23/standard/4/greedy": "07defe363719427eb51fb665a806bee26ce6a64f6b5ea4bfd0a6abd705f8790d",
    "42/14/0/-29/compact/3/greedy": "e541938fff03482c212bcb5ecf2c0f13e01ed77f4598e65f0f3db17e8645ab1e",
    "42/5/-2/-31/standard/3/culled": "6773c6f6e5381013fa349025ed2b0f40a1e799045423a6f412f6f4bc992a8184",
    "42/-32/0/-24/compact/4/greedy": "6b317ad8563a675b26714ab3ba08106e4a22ebcb3c0ca2171d3ca5ac1c3d0b31",
    "42/539006/0/-70290/standard/4/greedy": "eb657b67a5094f1c8a61b45ae98bda6b6957402f4d267c0db3ceb574362eab4a",
    "42/467519/0/5777/compact/3/culled": "045a449ddeecd31475a6fdf28be672c4b80c037403f5025af6979248ef852eec",
    "42/-740406/0/555624/standard/3/greedy": "69fec60ffd677d086c3de292f72947d7a7c0a24923589a4ad613bcc48c2e774f",
    "-7/0/0/0/compact/4/culled": "ac8754cfe7e1b51620bc05d56d759f0db18676ed2933df3fb1b3a129df7f678f",
    "-7/937499/0/-937500/compact/4/culled": "7174668c312bda2a91e9dd80562aab44f40acac0ef4e646a2cfe608a25a51214",
    "-7/-937500/31/937499/compact/4/culled": "f5e44eb3bd16d4534af3c102ce04459af98a20b5bebf21f9e422ac3b2fcf6403",
    "-7/5/-32/-5/compact/4/culled": "43da01017af0282c60ba240b07c42a5826f51bc26a1b38d358cb66574640650f",
    "-7/21/1/3/compact/4/culled": "153a8d7d2d3512ba9805f7692d9e1dcbbd22a466bc033c8335d842d660b0a3e0",
    "-7/-39/-2/-34/compact/4/culled": "0dd7dbdbdddc3db051efa7f152122b5cda2b0d2082ec55891524675cfc75cd84",
    "-7/32/0/31/compact/4/culled": "1f48d7068bfe759615ba828613d4f3cc40fbbe65d437356f44216929379000d6",
    "-7/-23/1/14/compact/4/culled": "41f1c6842108d58699d440cd5d950f80d3ee169be3ac149eabb3f678469ecf3d",
    "-7/-5/0/-30/compact/4/culled": "e234d1ab9f00eabf86a4cf01e9aa8e44b2fe7158636fbbcab82a358720caa490",
    "-7/17/-1/35/compact/4/culled": "d04d89b23ffc2566c61b77d8a145511aee900eb0afbdd1077acfa7eddb288d35",
    "-7/-12/0/-27/compact/4/culled": "0fffe22f76549e09b27943cc29ddbac099a979e61dec4c5f2b1c2e4c6bb4b3b7",
    "-7/-32/0/-14/compact/4/culled": "7a4a3fecd784c163cf159663ed9d17b9384b1261f1fd79e6d69321d8de43e3f4",
    "-7/-361940/0/-727119/compact/4/culled": "eaa1557f1a509a85776fc8cf91bc77e80efabb7e5042d614da84ba496a171fb3",
    "-7/37/3/-32/compact/4/culled": "0c8b23ab2094f37052ce1af7ea013e7827d991411df73070caf9b5ca887faad5",
    "-7/4/5/-7/compact/4/culled": "b0eb65c2c5471d81b134d7d837a05e41549ddd4d1c4b0aa49ae70aa8eca397eb",
    "-7/-8/-1/-3/compact/4/culled": "9d05f391b1e189788049063307e144c6c85e3bc369a03b7cd7ba82bc4d2bd901",
    "-7/-687816/-1/635735/compact/4/culled": "cdb9ebad47bd520d7f5a5460e3d87cc4c80a4eb4adee7ce0091e9fea31296f1c",
    "-7/4/1/-32/compact/4/culled": "5a91060fd4701d8e77a4ce6b559980a5096e214527974a7e5974421b9b9f64e9",
    "-7/558756/0/772397/compact/4/culled": "fdf57257fa1bc0732f35d3876344811aa2dd7d964fe51bb4884e6630710192f1",
    "-7/33/0/34/compact/4/culled": "93a05de7553a88c7a9e736d1fdf7e2c7fd278fb17e00a558ca5f91cbe35d95e6",
    "-7/-645165/-1/31406/compact/4/culled": "b21e8308f2fced2fa847ea63666ec65bd46bf05f8c937fb68cf358d8a64c25fb",
    "-7/39/-1/38/compact/4/culled": "11a253256c8e6ab1ae49265b418716dabf7e6a0350e880a58b03ae8261ca5f61",
    "-7/798061/-3/500638/compact/4/culled": "ae05b41d971c3cd9a380b5da13aa2a07692c4331e3b2962acb97a2b44b11c65d",
    "-7/-5/-1/37/compact/4/culled": "ba65ea6289806b6391f63537d35fc2ae513ab41c9ac230fbcb61f91a8d15056f",
    "-7/-901827/-1/804761/compact/4/culled": "03bb48a2d97efd3d4d2754150df60920bba0f4ff4cdeace9ff164c5c2a3baffc",
    "-7/-10/1/5/standard/4/greedy": "06788e3fc7be00fc71680fcb4943a28ea6442d286c36948d8436252e9b05fda1",
    "-7/-40/-1/-26/compact/3/greedy": "812e6693e089fc3e0f3d33706e6a8e3498ef9c21b8c5d4c4e8bb6473805e17d6",
    "-7/5/-2/21/standard/3/culled": "00e6252141f2002ca9062b08113f430f38bc7e4d72fc4260d9c442129627433e",
    "-7/253090/0/58035/compact/4/greedy": "9a671ca96f9dd41c1f6b3409b88bdc180cff97db377246c312c4659aaaf915c8",
    "-7/627914/1/-530221/standard/4/greedy": "610daa2157685b17f37032fb69d9eb1aad2e907033948834ae509170d40dc348",
    "-7/8/-1/23/compact/3/culled": "121a3b43c274f37c19a0701920f3a5bce8520e2edd31a4eb87c348d5e337975b",
    "-7/3/-2/-20/standard/3/greedy": "d5d36df78aadac3f8da5e5f08f6e9b6c98c58d10988359f629530a6006918d42",
    "hello world/0/0/0/compact/4/culled": "5ab289f6588098f5ebeb7cf5c6d78fa7fc34364471f6bb077c6b2af272e54dce",
    "hello world/937499/0/-937500/compact/4/culled": "42e1e06e1d41c7c77c3029cfd6bd8b633170a825287130b95396044444dc3b99",
    "hello world/-937500/31/937499/compact/4/culled": "f5e44eb3bd16d4534af3c102ce04459af98a20b5bebf21f9e422ac3b2fcf6403",
    "hello world/5/-32/-5/compact/4/culled": "43da01017af0282c60ba240b07c42a5826f51bc26a1b38d358cb66574640650f",
    "hello world/9/1/-20/compact/4/culled": "9a61d642771ba8d6407294832de218b171ea83df5dfe0a2ac256f45d5f8fc070",
    "hello world/-37/1/7/compact/4/culled": "5ef6fbe3621fe2b46d75872ebc635c246ac7fd2bef5982ba3937774fb5f96b75",
    "hello world/21/2/-31/compact/4/culled": "2ecef1f08cb6d78c67577a5f120c141544f83230907cd35b9a8cb4106824bb5d",
    "hello world/-823455/-1/861192/compact/4/culled": "c0cd35a74a994759aeee7218d906dc335b05f13028eeac9bb597c17f0e0d5eef",
    "hello world/27/-1/-36/compact/4/culled": "bce01ec1c7dda0aa796d8b0ff7c8dc3cb7b2f57b628e398d09d52913bfc94850",
    "hello world/-38873/3/457493/compact/4/culled": "d2a90860af6f7f34cd1ef91d6cd414ee9c7127370803337d5324285812de49ae",
    "hello world/11/-3/-29/compact/4/culled": "1ab6f92099778f6b9a535f4d2e13125c0bc1242eab964cfe1d0ad82ef4ef9fad",
    "hello world/14/5/-15/compact/4/culled": "ecba2bec66e250e4f5eead40ae8384e3f910387747a104ea38adfcfe49a840e2",
    "hello world/-30/0/-25/compact/4/culled": "3e77713002a98a27f7ecac2b49727f813cb367c15dca77cb618047520f0865ff",
    "hello world/10/0/-19/compact/4/culled": "f15ccfb008ca2099cc63397502ac85a5c515d7b6e3d5547aee8c4925f3d2dea9",
    "hello world/-3/-1/23/compact/4/culled": "fa14e23079b2319d4a1283c439ed93b95e6a9993fe307f5b7a198e922f841a05",
    "hello world/572224/-1/551440/compact/4/culled": "400a308fcd7c39880d93c7c043546598b5264d6b5b9b507bed435c6f547ef3f7",
    "hello world/-10/-3/-32/compact/4/culled": "e412ff0805e01d345c25972f03fa00f2d862d2f27b5bbfa3af686d523dc83326",
    "hello world/23/3/-31/compact/4/culled": "e58e94404a7e96fc4e3772b4e6c33b35e220d72c8905e340b6e6f1afe46b9f88",
    "hello world/9/1/32/compact/4/culled": "b05e45c05f2ba03c704b219352d7d92c7cdcd58bf27742ac6bfd054bb8ed23d3",
    "hello world/476145/0/130620/compact/4/culled": "2fd346342d0fe66c2fdec58dae37ec8be6c5ba86b61c96d956bd9180bb2711a9",
    "hello world/25/-2/-12/compact/4/culled": "aec04cad69b2ca9788a32c73832b20fa5784a9ac134903b2f294897b8b8b8742",
    "hello world/-34/1/-3/compact/4/culled": "bcb5f4722536040b874c799a8dd1b0fe1cdfe2635325f8ddd779ce15f962b96a",
    "hello world/-20/-1/-40/compact/4/culled": "9ea9ffffe793790f2b79c1d4feddd1e899e1eda466457d0e68c0b9da47e05a98",
    "hello world/-21/0/-17/compact/4/culled": "3337827eeaf316a8ad881055bbe27c08171ee0341eb42fb3544da2e77504256b",
    "hello world/-39/-2/-7/compact/4/culled": "ba24db8be3938873a1f447ebad9f9b20af3ce01121357112e8db7f2ace3d7d4a",
    "hello world/-22/-2/39/standard/4/greedy": "6ac91fff9706f1037b91c341fdee9996bf830f61c8fbbcde6246521c8c48cafa",
    "hello world/-768614/-2/39667/compact/3/greedy": "593b465f2fc0f9736cbf202b233517acd6423e89d77fc2ef6967ea857e4f955f",
    "hello world/0/0/-25/standard/3/culled": "dcd387b03972beec15c8eb05672d567b678cb29dae846dac51fb4c2ba16dda27",
    "hello world/3/1/-22/compact/4/greedy": "0bfc506bbded5e07993cec77ac96423f74cd86b72df258768c3251a2b0548df9",
    "hello world/-437177/-3/260384/standard/4/greedy": "29b1041cdf2770bcbdd6364e6eca9fe71225a7a6fd6d42b4ccc87112ade2ef83",
    "hello world/31/3/14/compact/3/culled": "65eb1ea4c8f6838e30350b3f416f62bce13fbbde9f102c586c9e73469da8bed7",
    "hello world/-801911/0/-133471/standard/3/greedy": "0ffc8e97f1bdda4049bddcc8f02ff2a74873aafac1f7a3fda3e5d804e595cc02",
    "9223372036854775807/0/0/0/compact/4/culled": "8b6c6ec91f5fbd42be9ec5fd7571806dbfc0901099cbf4e96ce2bc27a314d279",
    "9223372036854775807/937499/0/-937500/compact/4/culled": "83a89a1bbdbe85b77a6adbb85c62e785e5f405ecf99e926c8e5a4347a9d7c209",
    "9223372036854775807/-937500/31/937499/compact/4/culled": "f5e44eb3bd16d4534af3c102ce04459af98a20b5bebf21f9e422ac3b2fcf6403",
    "9223372036854775807/5/-32/-5/compact/4/culled": "43da01017af0282c60ba240b07c42a5826f51bc26a1b38d358cb66574640650f",
    "9223372036854775807/18/-1/32/compact/4/culled": "6cf481bba1b79fc1906ab164d2dba922bece97323c5fed755104828a22c38bb2",
    "9223372036854775807/-23/5/23/compact/4/culled": "a6a5b2ebbca904310f1d331f5c9fd285184579bb182d7eec00b9c09b20c39027",
    "9223372036854775807/-552498/2/-67320/compact/4/culled": "a8bf322e252ac7516f3ff86d872cc0752029c8383485567a6ec49e59792bad1d",
    "9223372036854775807/2/5/-25/compact/4/culled": "cf251d8aacdf943b9f027a02b284d9944c733871ac066be8e90ca91b1384f77a",
    "9223372036854775807/17/0/35/compact/4/culled": "82be5ae7d6ff29c28f5a07432e997159672681fae98781dbba3225391509f96b",
    "9223372036854775807/-34/2/6/compact/4/culled": "dbdd920ecfe672aed33b14dc2ee455d27aaa191b76e83c582d4134e3753b1a16",
    "9223372036854775807/-3/0/22/compact/4/culled": "469790232d0adf0325662d0af8fd6b8b2c5b4b5ce78d8259d290205e8e4c3cf0",
    "9223372036854775807/548866/-1/393098/compact/4/culled": "40f50b36f48a91fb2970f917b9a817b39d0ff2c0d7bb111413dfd0f0ecda7dd1",
    "9223372036854775807/35/-1/-6/compact/4/culled": "85f65ca3ba6277b0212943c4f51354502153314f7c0264b5af70f3d4343105be",
    "9223372036854775807/-40/-1/-3/compact/4/culled": "bba81167c15bf241d5bc94c9358fd86e193a9623299f8c0a12b3123597e6ab00",
    "9223372036854775807/-30/-1/-14/compact/4/culled": "5adf5e4d66032e04c8c5e11a0522f9b678f6dcfa8bf1188c0d2e146dcfcd3e38",
    "9223372036854775807/1/0/21/compact/4/culled": "aa999dd20fc691dcca249222647f7864718a19ced281698b69f6ce24aeb5deb9",
    "9223372036854775807/-13/0/-37/compact/4/culled": "7ac303bdd855018b5424d5297e84cd82d47259308c77cbc501dcc2ef328f659c",
    "9223372036854775807/-577531/5/301829/compact/4/culled": "c96ffeb958103da07e0d8c48c4428595a4309d468cc8c8072ea85302d9280dc7",
    "9223372036854775807/-8/0/18/compact/4/culled": "3603411bd19234e14aebd0ca8934e13b5f1174c0b18fa57b7475ad652a6d69c0",
    "9223372036854775807/-271911/2/-376739/compact/4/culled": "fc5a55a80cc01f1773b0eb8dc446f671e071ae2a008f92eed726b942f7b5a7b9",
    "9223372036854775807/-922268/3/-496873/compact/4/culled": "be3772f9ffc08b2bda6a9b2b20903d9814b81a4e56c0f44e94d193feb391faa0",
    "9223372036854775807/916151/-2/122389/compact/4/culled": "8267b35dca6b64618433bf04b8404a987e427952e3162ca50587cbbe4d012928",
    "9223372036854775807/-39/0/-18/compact/4/culled": "2e8dfafe5f656e5fdb377604a044da48d99f8da2a7b8be2e0f3fb3f748f89514",
    "9223372036854775807/32/3/-37/compact/4/culled": "029dd7e31a5938e14656d952bdb1fd5dad0da3bef9ede91d5f723886db9034fb",
    "9223372036854775807/-18/-3/-26/compact/4/culled": "551b3a2c2797bf37eac6e33d869bcab5f120593a7c22d7d67a8e55bd2309c0f1",
    "9223372036854775807/18/-2/19/standard/4/greedy": "efd73471ba9713f4835ed2e079fe5812123d384069b8257fa6dab74e8ee211a1",
    "9223372036854775807/32/5/30/compact/3/greedy": "8d39276f37598e4e501f685a323ad77cc9e23a230457d7ae4bbb2ebf4d56f363",
    "9223372036854775807/-36/2/-12/standard/3/culled": "af256b1c32c37d963911c68025e9b2cb25d618c19d1dfef65f3253e6c6335831",
    "9223372036854775807/-21/0/1/compact/4/greedy": "552d843f283a3d073e1b677fe9db4eabd9dd6cacb012ab7ee42392c9dd31d577",
    "9223372036854775807/-38/3/33/standard/4/greedy": "bd0a98b342f2112046a6b71ef70bb333c4a125de5ad20254e38cf0e37766b082",
    "9223372036854775807/6/2/-31/compact/3/culled": "04a8ddd3f01d2d7aa539744b7ec75d4b2b482974aec54e0f88259bd69184fdf8",
    "9223372036854775807/-18/1/-11/standard/3/greedy": "bd64dd4f9c949a53bc96528109fb932f8a0f606f4ddd8fde11dc7af924502b43",
}
# fmt: on


# -- servers ----------------------------------------------------------------------------------------

ENTRIES = golden_set()


def fetch_hashes(url: str, entries: list[Entry]) -> dict[str, str]:
    def one(client: httpx.Client, e: Entry) -> tuple[str, str]:
        seed, (cx, cy, cz), layout, ao, mesher = e
        r = client.get(
            f"{url}/v1/worlds/{quote(seed)}/chunks/{cx}/{cy}/{cz}/mesh",
            params={"layout": layout, "ao": ao, "mesher": mesher},
            headers={"Accept-Encoding": "identity"},
        )
        assert r.status_code == 200, (key(e), r.text)
        return key(e), hashlib.sha256(r.content).hexdigest()

    with httpx.Client(timeout=60) as client, concurrent.futures.ThreadPoolExecutor(4) as ex:
        return dict(ex.map(lambda e: one(client, e), entries))


@pytest.fixture(scope="module")
def servers(tmp_path_factory: pytest.TempPathFactory) -> Iterator[list[object]]:
    from _proc_server import ProcServer

    log_dir = tmp_path_factory.mktemp("determinism")
    started = [ProcServer.start(log_dir, wait=False, workers=1) for _ in range(2)]
    try:
        for s in started:
            s.wait_ready()
        yield [log_dir, *started]
    finally:
        for s in started:
            s.stop()


def test_golden_set_is_big_and_distinct() -> None:
    assert len(ENTRIES) >= 100
    assert len({key(e) for e in ENTRIES}) == len(ENTRIES)


def test_two_processes_and_a_restart_serve_the_library_bytes(servers: list[object]) -> None:
    from _proc_server import ProcServer

    log_dir, a, b = servers
    assert isinstance(a, ProcServer) and isinstance(b, ProcServer) and isinstance(log_dir, Path)
    assert a.proc.pid != b.proc.pid
    with concurrent.futures.ThreadPoolExecutor(2) as ex:
        from_a, from_b = ex.map(lambda s: fetch_hashes(s.url, ENTRIES), (a, b))
    expected = library_hashes(ENTRIES)
    assert from_a == expected
    assert from_b == expected
    # Across a restart: a new process, nothing cached, the same bytes.
    a.stop()
    restarted = ProcServer.start(log_dir, workers=1)
    try:
        assert fetch_hashes(restarted.url, ENTRIES) == expected
    finally:
        restarted.stop()


def test_the_library_output_equals_the_pinned_hashes() -> None:
    assert (int(GENERATOR_VERSION), int(FORMAT_VERSION)) == PINNED_VERSIONS, (
        f"pins are for {PINNED_VERSIONS}, now {(GENERATOR_VERSION, FORMAT_VERSION)}: "
        "regenerate with .venv/bin/python tests/test_determinism_http.py"
    )
    assert len(PINNED) == len(ENTRIES)
    got = library_hashes(ENTRIES)
    changed = sorted(k for k in PINNED if got.get(k) != PINNED[k])
    assert not changed, (
        f"{len(changed)} of {len(PINNED)} chunks changed without a GENERATOR_VERSION bump, e.g. {changed[:5]}"
    )


if __name__ == "__main__":  # print the pins for the current library (paste them above)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    print(f"PINNED_VERSIONS = ({int(GENERATOR_VERSION)}, {int(FORMAT_VERSION)})")
    print("PINNED: dict[str, str] = {")
    for k, h in library_hashes(ENTRIES).items():
        print(f'    "{k}": "{h}",')
    print("}")
