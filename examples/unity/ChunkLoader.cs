// A component that loads the chunks around the origin from a running voxel-worldgen service
// (scripts/run) and shows them: one child GameObject per chunk, three materials for the three sub-meshes.
// Unity 2020.2 or later (UnityWebRequest.result).
using System.Collections;
using UnityEngine;
using UnityEngine.Networking;

namespace VoxelWorldgen
{
    public class ChunkLoader : MonoBehaviour
    {
        public string server = "http://127.0.0.1:8000";
        public string seed = "hello";
        public int radius = 2;
        public bool flipZ = true;          // keep the world's handedness: north is Unity's forward
        // 0 opaque, 1 cutout (alpha test), 2 translucent (blended); shaders that read TEXCOORD0/1.
        public Material[] materials = new Material[3];

        IEnumerator Start()
        {
            for (int cx = -radius; cx <= radius; cx++)
                for (int cz = -radius; cz <= radius; cz++)
                    for (int cy = -1; cy <= 1; cy++)
                        yield return Load(cx, cy, cz);
        }

        IEnumerator Load(int cx, int cy, int cz)
        {
            string url = server + "/v1/worlds/" + seed + "/chunks/" + cx + "/" + cy + "/" + cz
                + "/mesh?layout=standard";
            using (UnityWebRequest request = UnityWebRequest.Get(url))
            {
                yield return request.SendWebRequest();
                if (request.result != UnityWebRequest.Result.Success)
                {
                    Debug.LogWarning(url + ": " + request.error);
                    yield break;
                }
                Mesh mesh = ChunkMesh.Build(request.downloadHandler.data, true, flipZ);
                var chunk = new GameObject(mesh.name);
                chunk.transform.SetParent(transform, false);
                chunk.transform.localPosition = new Vector3(32 * cx, 32 * cy, 32 * (flipZ ? -cz : cz));
                chunk.AddComponent<MeshFilter>().sharedMesh = mesh;
                chunk.AddComponent<MeshRenderer>().sharedMaterials = materials;
            }
        }
    }
}
