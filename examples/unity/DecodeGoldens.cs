// Test driver, outside Unity: builds each payload given on the command line with ChunkMesh.Build (against
// UnityStandIns.cs) and prints what was set on the Mesh, decoded to numbers, in the canonical text that
// tests/test_engine_examples.py also makes from the Python decoder (worldgen.wire.decode_mesh).
//   mcs -out:/tmp/decode.exe ChunkMesh.cs ChunkLoader.cs UnityStandIns.cs DecodeGoldens.cs
//   mono /tmp/decode.exe [--flipz] FILE...
//   mono /tmp/decode.exe --halves     (every float16 bit pattern as decoded by Half.ToFloat)
using System;
using System.Globalization;
using System.IO;
using System.Text;
using UnityEngine;
using UnityEngine.Rendering;
using VoxelWorldgen;

public static class DecodeGoldens
{
    // Integers as integers (zero unsigned), anything else as its float32 bits: the same text from any language.
    static string Num(float f)
    {
        if (float.IsNaN(f)) return "nan";
        if (float.IsInfinity(f)) return f > 0 ? "inf" : "-inf";
        if (f == 0) return "0";
        if (f == Math.Floor(f) && Math.Abs(f) < 16777216f) return ((long)f).ToString(CultureInfo.InvariantCulture);
        return "0x" + BitConverter.ToUInt32(BitConverter.GetBytes(f), 0).ToString("x8");
    }

    static string H(ushort h) { return Num(VoxelWorldgen.Half.ToFloat(h)); }

    public static int Main(string[] args)
    {
        var output = new StreamWriter(Console.OpenStandardOutput(), new UTF8Encoding(false));
        output.NewLine = "\n";
        if (args.Length == 1 && args[0] == "--halves")
        {
            for (int h = 0; h < 65536; h++) output.WriteLine(H((ushort)h));
            output.Flush();
            return 0;
        }
        bool flipZ = false;
        foreach (string arg in args)
        {
            if (arg == "--flipz") { flipZ = true; continue; }
            try
            {
                Dump(output, arg, File.ReadAllBytes(arg), flipZ);
            }
            catch (WireFormatException e)
            {
                output.WriteLine("file " + Path.GetFileName(arg));
                output.WriteLine("error " + e.Field);
            }
        }
        output.Flush();
        return 0;
    }

    static void Dump(TextWriter o, string path, byte[] data, bool flipZ)
    {
        ChunkHeader h = ChunkHeader.Parse(data);
        Mesh mesh = ChunkMesh.Build(data, true, flipZ);
        o.WriteLine("file " + Path.GetFileName(path));
        o.WriteLine("header format=" + h.FormatVersion + " generator=" + h.GeneratorVersion + " chunk=" + h.Cx + "," + h.Cy + "," + h.Cz
            + " layout=" + h.Layout + " ao=" + h.Ao + " mesher=" + h.Mesher + " stride=" + h.VertexStride);
        var attrs = new StringBuilder();
        foreach (VertexAttributeDescriptor a in mesh.layout)
            attrs.Append(" " + a.attribute + ":" + a.format + "x" + a.dimension + ":" + a.stream);
        o.WriteLine("mesh vertices=" + mesh.vertexCount + " indices=" + mesh.indexCount + " index_format=" + mesh.indexFormat
            + " submeshes=" + mesh.subMeshCount + " attributes" + attrs);
        Array verts = mesh.streams[0];
        var normals = (Vector3[])mesh.streams[1];
        for (int p = 0; p < mesh.subMeshCount; p++)
        {
            SubMeshDescriptor s = mesh.subMeshes[p];
            o.WriteLine("submesh " + p + " index_start=" + s.indexStart + " index_count=" + s.indexCount + " base_vertex=" + s.baseVertex
                + " first_vertex=" + s.firstVertex + " vertex_count=" + s.vertexCount + " topology=" + s.topology);
            for (int i = s.firstVertex; i < s.firstVertex + s.vertexCount; i++)
            {
                string v;
                if (verts is StandardVertex[])
                {
                    StandardVertex x = ((StandardVertex[])verts)[i];
                    v = Num(x.X) + " " + Num(x.Y) + " " + Num(x.Z) + " " + H(x.U) + " " + H(x.V) + " " + H(x.Block) + " " + H(x.Ao)
                        + " " + H(x.Face) + " " + H(x.Tile);
                }
                else if (verts is StandardVertexV1[])
                {
                    StandardVertexV1 x = ((StandardVertexV1[])verts)[i];
                    v = Num(x.X) + " " + Num(x.Y) + " " + Num(x.Z) + " " + H(x.U) + " " + H(x.V) + " " + H(x.Block) + " " + H(x.Ao);
                }
                else
                {
                    CompactVertex x = ((CompactVertex[])verts)[i];
                    v = (x.W0 & 63) + " " + (x.W0 >> 6 & 63) + " " + (x.W0 >> 12 & 63) + " " + (x.W0 >> 18 & 7) + " " + (x.W0 >> 21 & 3)
                        + " " + (x.W0 >> 23 & 3) + " " + (x.W1 & 255) + " " + (x.W1 >> 8 & 255) + " " + (x.W1 >> 16 & 63) + " " + (x.W1 >> 22 & 63);
                }
                Vector3 n = normals[i];
                o.WriteLine("v " + v + " n " + Num(n.x) + " " + Num(n.y) + " " + Num(n.z));
            }
            for (int k = s.indexStart; k < s.indexStart + s.indexCount; k += 3)
                o.WriteLine("t " + Index(mesh, k) + " " + Index(mesh, k + 1) + " " + Index(mesh, k + 2));
        }
    }

    static uint Index(Mesh mesh, int k)
    {
        return mesh.indices is ushort[] ? ((ushort[])mesh.indices)[k] : ((uint[])mesh.indices)[k];
    }
}
