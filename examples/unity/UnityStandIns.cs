// Stand-ins for the few Unity types the examples use, with Unity's signatures, so that `mcs` compiles
// ChunkMesh.cs and ChunkLoader.cs outside Unity. Mesh records what is set on it (DecodeGoldens.cs prints
// that). Not for use inside Unity: there the real UnityEngine assemblies take their place.
using System;
using System.Collections;
using System.Collections.Generic;

namespace UnityEngine
{
    public struct Vector3
    {
        public float x, y, z;

        public Vector3(float x, float y, float z) { this.x = x; this.y = y; this.z = z; }

        public static Vector3 operator -(Vector3 a, Vector3 b) { return new Vector3(a.x - b.x, a.y - b.y, a.z - b.z); }

        public static Vector3 Cross(Vector3 a, Vector3 b)
        {
            return new Vector3(a.y * b.z - a.z * b.y, a.z * b.x - a.x * b.z, a.x * b.y - a.y * b.x);
        }

        public Vector3 normalized
        {
            get
            {
                float m = (float)Math.Sqrt(x * x + y * y + z * z);
                return m > 1e-5f ? new Vector3(x / m, y / m, z / m) : new Vector3(0, 0, 0);
            }
        }
    }

    public struct Bounds
    {
        public Vector3 center, size;

        public Bounds(Vector3 center, Vector3 size) { this.center = center; this.size = size; }
    }

    public enum MeshTopology { Triangles = 0, Quads = 2, Lines = 3, LineStrip = 4, Points = 5 }

    public static class Debug
    {
        public static void LogWarning(object message) { Console.Error.WriteLine(message); }
    }

    public class Object
    {
        public string name;
    }

    public class Material : Object { }

    public class Component : Object
    {
        public GameObject gameObject;
        public Transform transform { get { return gameObject.transform; } }
    }

    public class Transform : Component
    {
        public Vector3 localPosition;
        public Transform parent;

        public void SetParent(Transform p, bool worldPositionStays) { parent = p; }
    }

    public class GameObject : Object
    {
        readonly List<Component> components = new List<Component>();
        public readonly Transform transform;

        public GameObject(string name)
        {
            this.name = name;
            transform = new Transform();
            transform.gameObject = this;
        }

        public T AddComponent<T>() where T : Component, new()
        {
            var c = new T();
            c.gameObject = this;
            components.Add(c);
            return c;
        }
    }

    public class Behaviour : Component { }

    public class MonoBehaviour : Behaviour
    {
        public Coroutine StartCoroutine(IEnumerator routine) { return new Coroutine(); }
    }

    public sealed class Coroutine { }

    public class AsyncOperation { }

    public class MeshFilter : Component
    {
        public Mesh sharedMesh;
    }

    public class MeshRenderer : Component
    {
        public Material[] sharedMaterials;
    }

    public class Mesh : Object
    {
        // What the examples set, for DecodeGoldens.cs to print.
        public int vertexCount;
        public Rendering.VertexAttributeDescriptor[] layout;
        public readonly Dictionary<int, Array> streams = new Dictionary<int, Array>();
        public int indexCount;
        public Rendering.IndexFormat indexFormat;
        public Array indices;
        public Rendering.SubMeshDescriptor[] subMeshes = new Rendering.SubMeshDescriptor[1];
        public Bounds bounds;

        public int subMeshCount
        {
            get { return subMeshes.Length; }
            set { Array.Resize(ref subMeshes, value); }
        }

        public void SetVertexBufferParams(int vertexCount, params Rendering.VertexAttributeDescriptor[] attributes)
        {
            this.vertexCount = vertexCount;
            layout = attributes;
            streams.Clear();
        }

        public void SetVertexBufferData<T>(T[] data, int dataStart, int meshBufferStart, int count, int stream = 0,
            Rendering.MeshUpdateFlags flags = Rendering.MeshUpdateFlags.Default) where T : struct
        {
            if (dataStart != 0 || meshBufferStart != 0 || count != vertexCount || data.Length != count)
                throw new ArgumentException("the stand-in takes whole buffers only");
            int stride = 0;
            foreach (var a in layout)
                if (a.stream == stream) stride += a.dimension * a.FormatSize;
            if (stride != System.Runtime.InteropServices.Marshal.SizeOf(typeof(T)))
                throw new ArgumentException("stream " + stream + ": " + typeof(T).Name + " does not match the layout (" + stride + " bytes)");
            streams[stream] = data;
        }

        public void SetIndexBufferParams(int indexCount, Rendering.IndexFormat format)
        {
            this.indexCount = indexCount;
            indexFormat = format;
        }

        public void SetIndexBufferData<T>(T[] data, int dataStart, int meshBufferStart, int count,
            Rendering.MeshUpdateFlags flags = Rendering.MeshUpdateFlags.Default) where T : struct
        {
            Type want = indexFormat == Rendering.IndexFormat.UInt16 ? typeof(ushort) : typeof(uint);
            if (typeof(T) != want || dataStart != 0 || meshBufferStart != 0 || count != indexCount || data.Length != count)
                throw new ArgumentException("index data does not match SetIndexBufferParams");
            indices = data;
        }

        public void SetSubMesh(int index, Rendering.SubMeshDescriptor desc,
            Rendering.MeshUpdateFlags flags = Rendering.MeshUpdateFlags.Default)
        {
            if (desc.indexStart + desc.indexCount > indexCount || desc.firstVertex + desc.vertexCount > vertexCount)
                throw new ArgumentException("sub-mesh " + index + " is out of the buffers");
            subMeshes[index] = desc;
        }
    }
}

namespace UnityEngine.Rendering
{
    public enum VertexAttribute
    {
        Position, Normal, Tangent, Color, TexCoord0, TexCoord1, TexCoord2, TexCoord3,
        TexCoord4, TexCoord5, TexCoord6, TexCoord7, BlendWeight, BlendIndices,
    }

    public enum VertexAttributeFormat
    {
        Float32, Float16, UNorm8, SNorm8, UNorm16, SNorm16, UInt8, SInt8, UInt16, SInt16, UInt32, SInt32,
    }

    public enum IndexFormat { UInt16 = 0, UInt32 = 1 }

    [Flags]
    public enum MeshUpdateFlags
    {
        Default = 0, DontValidateIndices = 1, DontResetBoneBounds = 2, DontNotifyMeshUsers = 4, DontRecalculateBounds = 8,
    }

    public struct VertexAttributeDescriptor
    {
        public VertexAttribute attribute;
        public VertexAttributeFormat format;
        public int dimension, stream;

        public VertexAttributeDescriptor(VertexAttribute attribute = VertexAttribute.Position,
            VertexAttributeFormat format = VertexAttributeFormat.Float32, int dimension = 3, int stream = 0)
        {
            this.attribute = attribute;
            this.format = format;
            this.dimension = dimension;
            this.stream = stream;
        }

        internal int FormatSize
        {
            get
            {
                switch (format)
                {
                    case VertexAttributeFormat.Float32: case VertexAttributeFormat.UInt32: case VertexAttributeFormat.SInt32: return 4;
                    case VertexAttributeFormat.Float16: case VertexAttributeFormat.UNorm16: case VertexAttributeFormat.SNorm16:
                    case VertexAttributeFormat.UInt16: case VertexAttributeFormat.SInt16: return 2;
                    default: return 1;
                }
            }
        }
    }

    public struct SubMeshDescriptor
    {
        public int indexStart, indexCount, baseVertex, firstVertex, vertexCount;
        public MeshTopology topology;
        public Bounds bounds;

        public SubMeshDescriptor(int indexStart, int indexCount, MeshTopology topology = MeshTopology.Triangles)
        {
            this.indexStart = indexStart;
            this.indexCount = indexCount;
            this.topology = topology;
            baseVertex = firstVertex = vertexCount = 0;
            bounds = new Bounds();
        }
    }
}

namespace UnityEngine.Networking
{
    public class DownloadHandler
    {
        public byte[] data;
    }

    public class UnityWebRequestAsyncOperation : AsyncOperation { }

    public class UnityWebRequest : IDisposable
    {
        public enum Result { InProgress, Success, ConnectionError, ProtocolError, DataProcessingError }

        public Result result;
        public string error;
        public DownloadHandler downloadHandler = new DownloadHandler();

        public static UnityWebRequest Get(string uri) { return new UnityWebRequest(); }

        public UnityWebRequestAsyncOperation SendWebRequest() { return new UnityWebRequestAsyncOperation(); }

        public void Dispose() { }
    }
}
