"""Determinism at scale: a golden set of 160 chunk meshes (5 seeds, far and near coordinates, both
layouts, both AO modes, both meshers) fetched over HTTP from two separate ``worldgen serve``
processes, and again from one of them after a restart, hash identically, equal the library's own
``World(seed).chunk_mesh`` and equal the SHA-256s pinned below, in wire format v2 (the default) and
v1 (``format=1``: the library's for all 160, over HTTP for a quarter of them).

The pins belong to (GENERATOR_VERSION, FORMAT_VERSION) = PINNED_VERSIONS (v1's to PINNED_V1_VERSIONS):
any change of output fails this test until the generator or wire format version is bumped (which
changes every ETag, so caches stay correct) and the pins are regenerated with
``.venv/bin/python tests/test_determinism_http.py``.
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


def library_hashes(entries: list[Entry], fmt: int = FORMAT_VERSION) -> dict[str, str]:
    worlds = {s: World(seed_to_int(s)) for s in SEEDS}
    return {
        key(e): hashlib.sha256(
            worlds[e[0]].chunk_mesh(*e[1], layout=e[2], ao=e[3], mesher=e[4], format=fmt)
        ).hexdigest()
        for e in entries
    }


# fmt: off
# Wire format v1 (format=1, still served): the bytes of every server before v2. They change only with
# GENERATOR_VERSION.
PINNED_V1_VERSIONS = (1, 1)
PINNED_V1: dict[str, str] = {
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
PINNED_VERSIONS = (1, 2)
PINNED: dict[str, str] = {
    "golden/0/0/0/compact/4/culled": "714c2da0dfa6ae34ad067637252abfbbf947f37ed1abffe2fe3a08490e2a57ed",
    "golden/937499/0/-937500/compact/4/culled": "0ed2c93e2128555ce574377d7f76c6a8baa70ea419d911ec27fa3ffce01e530d",
    "golden/-937500/31/937499/compact/4/culled": "f32dadf78955a31fe6002a0b754012fbc4d0bca328dc9880e482e7c140454a1a",
    "golden/5/-32/-5/compact/4/culled": "d8764b88f7f2ed1c6316753c09f75e9dbe51a4245a063923c9b862ee58e669b0",
    "golden/-219948/-3/-785918/compact/4/culled": "7e7e5c582ad363f2079a9a811b3370edde764e98e09b6cf59e8f49c2442bd1d7",
    "golden/499803/0/-766791/compact/4/culled": "ee0ded6783e4cb5759b0386c755ae36fabb3a09a11d83dcbccdd9f5d00b14dee",
    "golden/-33/-3/30/compact/4/culled": "170becdccb4d51ba9a2612ef5a2cf7a340da19f68d6da0858895b552424a53c8",
    "golden/-26/2/38/compact/4/culled": "310c7849c4744d782461b8243fce7acd7b669ee150145ab457749b62fd579d3d",
    "golden/33/1/-36/compact/4/culled": "a7b82e2b0a829518dbd369a7219f466a06eca33ab416818592a36ec1626300bb",
    "golden/-32/-2/-19/compact/4/culled": "7b0cbcd1ff4874084ca3c532d13f30e2b8f14fbcb460208db22ccacdb19060d0",
    "golden/473490/1/708343/compact/4/culled": "4a124c8ffec1a9f59a112872af9d991d8df535071f2d9201a9ed291962b201fa",
    "golden/-33/3/-13/compact/4/culled": "67ee4585e7e5236af520cbfe54fe4ffe59a9834f47ed87dfa8edc9d45acb2e5a",
    "golden/395836/0/-706077/compact/4/culled": "5eefdb2906c7176482ef75d90e065130c31570dc9de549e02a5fd6300e74b415",
    "golden/38/-1/-13/compact/4/culled": "f5d63641a423bee753d0c3203277675275ca9c1567a4f9db7842e02db10b24bd",
    "golden/-3/0/-34/compact/4/culled": "cf5de7a8923143de719aa5072fb3c158b22b03cb7fe4a21607d592cb78c9a335",
    "golden/8/3/-14/compact/4/culled": "9db361a98d1a54fc24119cae830da267b08c1efc8e2b70d80d64e8027f61308d",
    "golden/3/-1/39/compact/4/culled": "60cc970d6b5d09193cc1cc7681c2ee6e5f237f27ac671a9346fc149672ea1e20",
    "golden/586170/1/533994/compact/4/culled": "e866dc379b4bf83f68f9f9785fcec2c501a7a9e9638ac242bc0b8225cfcbd918",
    "golden/-25/0/29/compact/4/culled": "2cc12c63535cb81b961121d7d8fd05f7d50a8c1af55c8b037fe824da3a31823b",
    "golden/6/2/4/compact/4/culled": "c1b52b22bf04088d12a99d830eca8b54b46a73009f25b1a6130d096676eefab1",
    "golden/-33/5/-14/compact/4/culled": "6e62fdbb45706fb0305153fd929339663bb5b03d9d9590bafb6cd01a4e8bac1c",
    "golden/3/0/-18/compact/4/culled": "899041f9e06f15653823d50ace213662e1ec89cf4a087bac6b4f426cc851f02e",
    "golden/-17/1/-40/compact/4/culled": "425d59a44628479d0b27663bc5c955c9b05a3a5595c1be48aeecb117793acd9a",
    "golden/-7/3/35/compact/4/culled": "38d719ef8522fa7d8ef4a27d44f13b20d89cb671f2e4a061912d9692787a0de2",
    "golden/-11/5/-2/compact/4/culled": "b640f6b052b10a977dffbb388d96c5fa4a228df9ec75ee1853bfe008e1701ad0",
    "golden/-10/0/-29/standard/4/greedy": "5e5ceab4f3aaa0890df923756a072e814ea72d6c1dc3a889b246dbf1227cbeae",
    "golden/37/0/-7/compact/3/greedy": "0511096c631b3288226f3bd34d0502bfaa05a2b6183ee2e50284619f29b7f8e2",
    "golden/-8/5/11/standard/3/culled": "33215930c0959ce785d1959bb1c1f89f33ec4e500fcb3ce944f95a96308a9e6b",
    "golden/12/1/-18/compact/4/greedy": "0c830731589245198511559f0bc65ec7c5897e194ef4df654061257b84751cba",
    "golden/-37004/-3/-433236/standard/4/greedy": "467d77326e9ba225706970e20e0b3b74ba3c93eeca7a55e49eb52b4696b80bb2",
    "golden/-2/-1/9/compact/3/culled": "5c5ead15c862659bf5fee3f3cffe75d79cbdbf3ff108d1eac5569d5341598cc2",
    "golden/-5/0/18/standard/3/greedy": "dc2bbeef55f4c9edefe1555da61ad03d82f242c4eee417869c8d2435edab10a2",
    "42/0/0/0/compact/4/culled": "74c428adc780345248b6ed695ead0629bfeb3223e4ed5a834b14d466d4844219",
    "42/937499/0/-937500/compact/4/culled": "0ed2c93e2128555ce574377d7f76c6a8baa70ea419d911ec27fa3ffce01e530d",
    "42/-937500/31/937499/compact/4/culled": "f32dadf78955a31fe6002a0b754012fbc4d0bca328dc9880e482e7c140454a1a",
    "42/5/-32/-5/compact/4/culled": "d8764b88f7f2ed1c6316753c09f75e9dbe51a4245a063923c9b862ee58e669b0",
    "42/33/0/37/compact/4/culled": "6a13c1f757f838b72d5997f6f06baa3495c3bbfbd37a7409669696e30c452b26",
    "42/-2/0/-8/compact/4/culled": "5e235192c653487e80a58f5ac20bab65d538201e2548f697cd7d112993e1ac36",
    "42/15/0/-25/compact/4/culled": "4bc7483af181ad9f5e7463c04ca22cc85031e13df39a1399f17ae8293fd9d900",
    "42/14/1/-20/compact/4/culled": "fd477ff715d9a5dbef051af063e39152b8387bd1fda0298cbadb16e21de75784",
    "42/-538867/1/529274/compact/4/culled": "fd5d0363717fb9188d1dda11eda88fafe2b8d5f2df6d73df9e6f26efb4df6c91",
    "42/-552552/5/474920/compact/4/culled": "1c6ed066079179f12e3764463dbad2601789e1519500191d62c96aef2cad8084",
    "42/-9/5/-9/compact/4/culled": "7ee3599fec748d03eafcfb7d722694a7c904f1300b4526f2a542552617c13244",
    "42/-13/-1/21/compact/4/culled": "a5433cfa667e25a5d7e56b35b44d5c317f898f001222f5b89a8f90e761e7fdbd",
    "42/-15/0/-20/compact/4/culled": "2ffdd20304c01df7105913403e4e8609ea051a8d59c113143f389a224c9639f5",
    "42/-5/1/28/compact/4/culled": "14fa7506bffa558b81fdd451faf3712784c11433b64a91b7794a6e27ae0594b1",
    "42/25/-1/-8/compact/4/culled": "fb3a7fda94e8ed6d0fa76679f1ab23ba1f4e4f15bdb467ebf7889e5fd682a678",
    "42/-36/1/37/compact/4/culled": "ddfc08fe9c4c24f3cc9c68e6523f9354af03743380826a1d92bdcdafc207b497",
    "42/-38/-2/13/compact/4/culled": "e892b2e8e46a7299e4afe802ea816e402d6c8fdd767abc5d411b35bd04ce3bcc",
    "42/-26/1/-39/compact/4/culled": "cb966e948106fb1cf2a3013af324d264a1bc8bc3b569c64c7f8d4a96395ffe83",
    "42/-32/0/-23/compact/4/culled": "9016fbd4d4d1f48ee7856c4169ed9ae755d1c4ad1b04c5ee30448dc3703c8f7d",
    "42/5/0/27/compact/4/culled": "6c2c6865019b4c5543d7dd273f00940bbd164b77cb1b42db679f226c0cc91a8b",
    "42/-32/3/34/compact/4/culled": "6ad937dd9052301645ffb1a17a4d2662b9c40db2ab6eace574a0af2abd829776",
    "42/17/0/0/compact/4/culled": "6dbfea19d8b1a9e9752cfd0971f6125ca61bad4aecb78ad9e76c6c945ab481c8",
    "42/22/-3/8/compact/4/culled": "b7ae8dcd1f265929cf641f37d9b4265aa56c75d580f352e637b9b3143d624fd3",
    "42/33/5/15/compact/4/culled": "eb0eecc3e292b3a52f82faef8f265d3438d14492b7198e7dd06a0571f6ead082",
    "42/-19/-1/29/compact/4/culled": "4c16dc0c2b94549122036feeab21e5ac1a2335f269653fbbb1eb59fcc52c390b",
    "42/-10/0/-23/standard/4/greedy": "98d0bfa0827f7fd9b850d0886686a4263305e1a977ccf1acced6aebb3becadc6",
    "42/14/0/-29/compact/3/greedy": "42fb739fdae942a8499c0e42afa75b1b5c49f1298d7ff4300ee09827be05d290",
    "42/5/-2/-31/standard/3/culled": "f9a1671caaaea03c560a20de5be59abab3d2b1e8ea51d720feb857f8035aab76",
    "42/-32/0/-24/compact/4/greedy": "f797dcf2557a8802d9bd723100a446ec3bd414fd4b78a047ca31b8582ec1841f",
    "42/539006/0/-70290/standard/4/greedy": "882ed0748b0b6e8fa22bb29a0faa46e6eda11823e7cbca6e84ff8f007effe89e",
    "42/467519/0/5777/compact/3/culled": "5a567a42ba81ca3a8af1f5d246c9f269b8e4e80a9aa9c4dad60c86c87a2591dd",
    "42/-740406/0/555624/standard/3/greedy": "6f69f22f06899ff0faa366c7965bf434c36bace77807ca9797e48946c643d7fb",
    "-7/0/0/0/compact/4/culled": "4caafa740bb5b11f4aa70a4cce50248a5d9baba8579229306b63ceebb596e0b8",
    "-7/937499/0/-937500/compact/4/culled": "93c044123dcb821f187c669a1d758acd90232ee6da1198b1604b1ef04f78822e",
    "-7/-937500/31/937499/compact/4/culled": "f32dadf78955a31fe6002a0b754012fbc4d0bca328dc9880e482e7c140454a1a",
    "-7/5/-32/-5/compact/4/culled": "d8764b88f7f2ed1c6316753c09f75e9dbe51a4245a063923c9b862ee58e669b0",
    "-7/21/1/3/compact/4/culled": "4cfd80407f40059c56de1bd9ce7a4fe2ae7196be68f0cbacfc9b205da53e1283",
    "-7/-39/-2/-34/compact/4/culled": "f4044ce8a7269d9a2d7d0d95528645ca4ef3d4234aec7773f2e287814d398bb5",
    "-7/32/0/31/compact/4/culled": "45435b53cb22725737166cf2ba244f36eb402d53a8bcd668a12f924150bf45fc",
    "-7/-23/1/14/compact/4/culled": "1d3003759fb96e132aefc2ecde6e36ff62fe6041c9280163e7580f9ba8384ec9",
    "-7/-5/0/-30/compact/4/culled": "9674e6bd440e94acfb8723c36ddd5fc7bce083f6d388a5a893de46fb13e2896d",
    "-7/17/-1/35/compact/4/culled": "7b6d917da7875c8848d5f90430099ffeb4c9aa2ee6a34dc2b302d5a17cf609f7",
    "-7/-12/0/-27/compact/4/culled": "e28f1036ad32a3c3762169236ad2ddc3e96d74986f7fd54433871c59bae0434f",
    "-7/-32/0/-14/compact/4/culled": "ac2e24be91efba839cd0303e33bf064bde67d541100e7b6cdb39d37f837dec3c",
    "-7/-361940/0/-727119/compact/4/culled": "1c44480829add0fa23a4fa4de3bfb4a494099f3fb0ded14b493a78267356d847",
    "-7/37/3/-32/compact/4/culled": "89d13c916836990c159d8a551a026eedec59d88bc5c078c211c9b1a9162b01c4",
    "-7/4/5/-7/compact/4/culled": "5f77788ef4eb8c20a1a934e8483eb936f8ac2f7e8d1470e27c0c9d2dca939e36",
    "-7/-8/-1/-3/compact/4/culled": "98e6277d6dab0095043c671d3f568a331a420c997aadd708064253963919020e",
    "-7/-687816/-1/635735/compact/4/culled": "20c891d1bcce3a58abd107bd1536d022a71187b6bc71fe0255a629b8892a61b3",
    "-7/4/1/-32/compact/4/culled": "d2dc7c673697026f50f86f50e84d9c2564769d4c3ddd04acdf93ed485006c841",
    "-7/558756/0/772397/compact/4/culled": "bc49ec9665557f44ec9d456eba013855458f4de86b3a67dfb00f7d2e650de3cc",
    "-7/33/0/34/compact/4/culled": "ed607ea7883170267238ea2de615c69ec1e93411ccb8abd91772066dc436d3ca",
    "-7/-645165/-1/31406/compact/4/culled": "5e391665b5165e2d3a6a710bcfd63dfa0ee37f70f071dde0b78cbae4b2d874b8",
    "-7/39/-1/38/compact/4/culled": "343ddee27bd0fef0cb89bb2281f148bf13bf094ea26e85b30203d275acb20bd2",
    "-7/798061/-3/500638/compact/4/culled": "9a41dc9f0dd226d3890167149f552bf3fd5ff4997dfb47bebada77dcf4388cf9",
    "-7/-5/-1/37/compact/4/culled": "fa070617f897f09d93c92583a314c98f3c1d7cacdd97179e0a0d7e63307d3cfa",
    "-7/-901827/-1/804761/compact/4/culled": "228d3fd65755a50dca0309e500f6e68ad793b0b230f58d843e6f191973aab3be",
    "-7/-10/1/5/standard/4/greedy": "7a5b7bff145021ec91b6ec03a169dc0695794c2128bdff5c8f94e6543a8627ca",
    "-7/-40/-1/-26/compact/3/greedy": "4e828e680b7e14348d6eee32a325e42bbd56d67020c009bc7805362c1ed6e760",
    "-7/5/-2/21/standard/3/culled": "484e3fa6bd54a7386ecf72cffe7c36f93bdb9b784c61f731937717089af503b5",
    "-7/253090/0/58035/compact/4/greedy": "cd42e45a70b6c4f67a8040f9f6f0c491f30624e12775210e618e9bee7df1b33a",
    "-7/627914/1/-530221/standard/4/greedy": "c3834a0feba03fef506f4c7ba49848b9234eb5234bfea2e976755a5873196367",
    "-7/8/-1/23/compact/3/culled": "f4b6da701a03c623d7a84e0beb8cddfadad584f7b0cd17b52556d0604b4cd51c",
    "-7/3/-2/-20/standard/3/greedy": "dd685c2b257265d77ae51425e49e1314dc7ad39614d23c92b7e2c6857a4690c3",
    "hello world/0/0/0/compact/4/culled": "a758de7b6fbd0d8db0eb829c636d2b2d3901897d9abd9e73e3839261e80d6bc6",
    "hello world/937499/0/-937500/compact/4/culled": "0ed2c93e2128555ce574377d7f76c6a8baa70ea419d911ec27fa3ffce01e530d",
    "hello world/-937500/31/937499/compact/4/culled": "f32dadf78955a31fe6002a0b754012fbc4d0bca328dc9880e482e7c140454a1a",
    "hello world/5/-32/-5/compact/4/culled": "d8764b88f7f2ed1c6316753c09f75e9dbe51a4245a063923c9b862ee58e669b0",
    "hello world/9/1/-20/compact/4/culled": "643f9a15f34f756aae597cce3118d1a14ceeace9b6c337934ebc898d68cec6e0",
    "hello world/-37/1/7/compact/4/culled": "7c48a55ad89eb50bd7bd0d683bcda6673f23e2eef828a187cc79de852375fe9b",
    "hello world/21/2/-31/compact/4/culled": "e8e8e807e74ce7dae2e3fd8f6017729c08a472a6e682b1afb48e77be845ec3e6",
    "hello world/-823455/-1/861192/compact/4/culled": "0d5543d9f5ff66b7b55a3e374e4a8ec2a88236bbedcf61e6f3b46578409a1889",
    "hello world/27/-1/-36/compact/4/culled": "5533b981123f21523cfdd7f251246c7b6734a879053b759aaeee53fa990fa129",
    "hello world/-38873/3/457493/compact/4/culled": "d5ff3f6421ec25ad09626f1ad77476808ab00c8f697e386e939443963f1c3e66",
    "hello world/11/-3/-29/compact/4/culled": "947b8b7601fb00b8001e6206a7bef35327c7b60daa91b64121d7bd083433732f",
    "hello world/14/5/-15/compact/4/culled": "27208559756873dda927a2770ecc6fe9377ee019e66286eae98fed9d0f453e91",
    "hello world/-30/0/-25/compact/4/culled": "e5e39f1c59f82c05251348dec95fb7734548d9a4711638aa55ea590c4c92976c",
    "hello world/10/0/-19/compact/4/culled": "bb3e6fa826f2a58106db22e17c9f0a244bfad8e0d78243e13ff4da308acfbc63",
    "hello world/-3/-1/23/compact/4/culled": "1035efee50c11fbb1835483edbb1f4868e3e1b4070d70923866ab46c656e7d91",
    "hello world/572224/-1/551440/compact/4/culled": "e9b21c51ef9a77970960878695088af60397132cd2dc368149bddb7610e10e48",
    "hello world/-10/-3/-32/compact/4/culled": "d317f1644a6aaa70c930f3349a16393c08ff695dfa917cca34075d8ba24e9c67",
    "hello world/23/3/-31/compact/4/culled": "f5babc350dc3f3f81997e624aa60478cdd82658b8514d11d1ab78db24512b166",
    "hello world/9/1/32/compact/4/culled": "0e58599b6b516db4bd23bc385d2d6c8cd86941a60c258a34126862cac662924b",
    "hello world/476145/0/130620/compact/4/culled": "fcf899b762355d71c16da8cffd59836ba82c34671e62e5c2431f3c2e3caff60d",
    "hello world/25/-2/-12/compact/4/culled": "8238313dd7c1f9d9d02a6591c5b01d9de765dff37e33347386a77fc9824125e1",
    "hello world/-34/1/-3/compact/4/culled": "8a5dd6e0fd0dc7d5fb6ae47f19e534b03e509ebd9cbb0acc5a398ce1dd6c24f1",
    "hello world/-20/-1/-40/compact/4/culled": "d7c27725cb9326bc7562edaf4d847f3587dc5f81a197fec56862c14e8c468015",
    "hello world/-21/0/-17/compact/4/culled": "3d663c97dd15608ee89bee277f6309a0dc2c82e64eb0c8fac564e361ee99fe38",
    "hello world/-39/-2/-7/compact/4/culled": "daeffe0818000e43e60ebb7cb3737a3ee981fbf201d4ca42a9226de24a79f5e5",
    "hello world/-22/-2/39/standard/4/greedy": "5b7562425b0fef6aa00a076871ab269a5c7cd537b3c705e6bf558d1db108f292",
    "hello world/-768614/-2/39667/compact/3/greedy": "4a205d8105c5f96f5705ee6b7ff21119bd917e2dc4ab71081cbdcd15c8df3d0c",
    "hello world/0/0/-25/standard/3/culled": "64b6e355fb8533dcf846f7dc19ca5cd93322f0d3b9866f55e5c1f2d31c838875",
    "hello world/3/1/-22/compact/4/greedy": "1379e98d8c94edea87fcd26fae62bc273ed48f9b000c4a17d6a7c3c77f3d01be",
    "hello world/-437177/-3/260384/standard/4/greedy": "2d40d48842fbd5de71a8e7e5894d8330e4ab42f7557458ec27b13a7e4e082354",
    "hello world/31/3/14/compact/3/culled": "6677c85b7edc185a92d3b3f7df5e1e471d5afb7604c80abd1f1bf63e4a679563",
    "hello world/-801911/0/-133471/standard/3/greedy": "3149312844224438935cf924be098b2ae9f93f3208cad6025776c7fc68d0a011",
    "9223372036854775807/0/0/0/compact/4/culled": "127c1cd32cf4f21856305a000bd26be1f61bca3d8668388afe85d6b05e0fab9f",
    "9223372036854775807/937499/0/-937500/compact/4/culled": "89aa82892880e99447d9d44f416bb4656f201de37e6edc3115e3a3554161b173",
    "9223372036854775807/-937500/31/937499/compact/4/culled": "f32dadf78955a31fe6002a0b754012fbc4d0bca328dc9880e482e7c140454a1a",
    "9223372036854775807/5/-32/-5/compact/4/culled": "d8764b88f7f2ed1c6316753c09f75e9dbe51a4245a063923c9b862ee58e669b0",
    "9223372036854775807/18/-1/32/compact/4/culled": "2b1e8fc4b9d219d7ada1a15f8b2abf78ce84726c9daf764b63bc8917654acac0",
    "9223372036854775807/-23/5/23/compact/4/culled": "a5d4c0b4d72f6268ac119a4adbeb4d784913d1bf5455dd9ed0bd637bd7b6206e",
    "9223372036854775807/-552498/2/-67320/compact/4/culled": "b7e71732cf93a9a0d024478d0650134fd0de139e69d1540622f7c9c0fd35be6d",
    "9223372036854775807/2/5/-25/compact/4/culled": "4975f9384bd847e14d4903f22c95c1f7d0bdc40ff8ab3c6f0ba61d9a4d80eb35",
    "9223372036854775807/17/0/35/compact/4/culled": "782ce378c6f9f0790a0abc765ffbda6296a10be991e3c4f6d093485126bdf763",
    "9223372036854775807/-34/2/6/compact/4/culled": "d844778eaafbf14b83085a502368526fb8863797b251efe03c5b59e7bc71bd50",
    "9223372036854775807/-3/0/22/compact/4/culled": "6a55702068614885efd86b3ae2cab70210b2c0d7fae562c06b4dd9f99cf6a69c",
    "9223372036854775807/548866/-1/393098/compact/4/culled": "bb9cef0a2100046e48b4f4ee5378d9925b9b4484e3c9b677c08d26b1ddb4cf14",
    "9223372036854775807/35/-1/-6/compact/4/culled": "a622aa2d3f8f2a953e2c81de19ee742487ac97d34159f535e0f493f5da669fef",
    "9223372036854775807/-40/-1/-3/compact/4/culled": "76b4ca42be03b9a327cf08ecb9b559b82a9b264029a7709aee36f387e3c563c7",
    "9223372036854775807/-30/-1/-14/compact/4/culled": "4a1de25a293eb5c8245bb9a908c8f3302bf6ffbc352c755493c478f9d8254537",
    "9223372036854775807/1/0/21/compact/4/culled": "3c296419dd95f1b51d19b0dd9e6e08e51e2b826dab817d29a528ae7921acab11",
    "9223372036854775807/-13/0/-37/compact/4/culled": "19b4fe2cc2267e9ad7b027f3737c181cc37f0f70d49ba435cf448003c8b2cba1",
    "9223372036854775807/-577531/5/301829/compact/4/culled": "7accbdab9d7abb15380e156d18477b1fe708c5d26c2301a7299d213053f1e1b3",
    "9223372036854775807/-8/0/18/compact/4/culled": "7c626a280dd5e3bdd38b07e6f0f42792b133d358f01f94804745526563232c42",
    "9223372036854775807/-271911/2/-376739/compact/4/culled": "f56078e0bec60cdc497dc432fc344a1f345691eeeb03ffef1786b7c67d0a13c2",
    "9223372036854775807/-922268/3/-496873/compact/4/culled": "5213a85083cb479c0f971fe268971f9a9a5298362be61210f251ffb832da87ad",
    "9223372036854775807/916151/-2/122389/compact/4/culled": "d6c096167cc90dcebbfec5a067f18aa60279e04cb7b2762da396ddbf2d5a2340",
    "9223372036854775807/-39/0/-18/compact/4/culled": "feb5ad553bdd626fb20d9e400c87a7685fc8794b326bda95816d7b71740056c0",
    "9223372036854775807/32/3/-37/compact/4/culled": "3c915f4f5cd1e0c41836e5a49f635d79a10f967261bf4b13ce7206ef053c4fcb",
    "9223372036854775807/-18/-3/-26/compact/4/culled": "74e9bb9bfa0856834c903a77cf1998cb6c83a2e7cc4a4c7cb2939105b53b79ea",
    "9223372036854775807/18/-2/19/standard/4/greedy": "481da46fd22ea618233ff442288b67a7f4c344c51c5059e535f7466c574ebb0f",
    "9223372036854775807/32/5/30/compact/3/greedy": "b131a66c9d1d093e5996885e94b3c614c526c1a896d63dd05fa418bf0c4edad8",
    "9223372036854775807/-36/2/-12/standard/3/culled": "6aa109eaa0c8473f32b65d5d7b6006c6ea1dca93f6351a7ff2d66b35d16edd21",
    "9223372036854775807/-21/0/1/compact/4/greedy": "1c275153581b697e78bf7051c72f74928da56d940b990854db0f6a1c9e946244",
    "9223372036854775807/-38/3/33/standard/4/greedy": "f837c7a7b10e6ecfd87d16dd1d57196443b153de9648f27867d82408f9dbe41d",
    "9223372036854775807/6/2/-31/compact/3/culled": "432032978899df02c3aa8e219fd34dda4075fb7b0f49979f92e672e9e40d9595",
    "9223372036854775807/-18/1/-11/standard/3/greedy": "616ff286bf5099aaccad5c2ce9cb62a6c39c16f43b780ec9480971e8a5ec80d4",
}
# fmt: on


# -- servers ----------------------------------------------------------------------------------------

ENTRIES = golden_set()


def fetch_hashes(url: str, entries: list[Entry], fmt: int | None = None) -> dict[str, str]:
    """SHA-256 of each entry's mesh over HTTP, in wire format ``fmt`` (None: the server's default)."""
    extra = {} if fmt is None else {"format": fmt}

    def one(client: httpx.Client, e: Entry) -> tuple[str, str]:
        seed, (cx, cy, cz), layout, ao, mesher = e
        r = client.get(
            f"{url}/v1/worlds/{quote(seed)}/chunks/{cx}/{cy}/{cz}/mesh",
            params={"layout": layout, "ao": ao, "mesher": mesher, **extra},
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
    # v1 stays servable: format=1 gives the v1 bytes (every fourth entry, both servers).
    some = ENTRIES[::4]
    v1 = library_hashes(some, 1)
    assert v1 == {k: PINNED_V1[k] for k in v1}
    assert fetch_hashes(a.url, some, 1) == fetch_hashes(b.url, some, 1) == v1
    assert all(v1[k] != expected[k] for k in v1)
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
    assert (int(GENERATOR_VERSION), 1) == PINNED_V1_VERSIONS, "regenerate with .venv/bin/python tests/test_determinism_http.py"
    assert len(PINNED) == len(PINNED_V1) == len(ENTRIES)
    for fmt, pins in ((FORMAT_VERSION, PINNED), (1, PINNED_V1)):
        got = library_hashes(ENTRIES, fmt)
        changed = sorted(k for k in pins if got.get(k) != pins[k])
        assert not changed, (
            f"format {fmt}: {len(changed)} of {len(pins)} chunks changed without a version bump, e.g. {changed[:5]}"
        )



if __name__ == "__main__":  # print the pins for the current library (paste them above)
    sys.path.insert(0, str(Path(__file__).resolve().parent))
    print(f"PINNED_V1_VERSIONS = ({int(GENERATOR_VERSION)}, 1)")
    print("PINNED_V1: dict[str, str] = {")
    for k, h in library_hashes(ENTRIES, 1).items():
        print(f'    "{k}": "{h}",')
    print("}")
    print(f"PINNED_VERSIONS = ({int(GENERATOR_VERSION)}, {int(FORMAT_VERSION)})")
    print("PINNED: dict[str, str] = {")
    for k, h in library_hashes(ENTRIES).items():
        print(f'    "{k}": "{h}",')
    print("}")
