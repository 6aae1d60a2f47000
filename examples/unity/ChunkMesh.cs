// voxel-worldgen chunk meshes (wire format v2 and v1, docs/wire-format.md) as Unity meshes.
// Drop this file into a Unity project (2019.3 or later: the advanced Mesh API). It reads the 92-byte
// header and the three sub-mesh records, checks them and the indices like the reference decoder (not the
// vertex values), and builds one Mesh with one vertex buffer, one index buffer and three sub-meshes:
// 0 opaque, 1 cutout, 2 translucent.
using System;
using System.Runtime.InteropServices;
using UnityEngine;
using UnityEngine.Rendering;

namespace VoxelWorldgen
{
    /// <summary>A payload that is not a valid chunk mesh; Field names the wrong field, as in worldgen.wire.</summary>
    public class WireFormatException : Exception
    {
        public readonly string Field;

        public WireFormatException(string field, string message) : base(field + ": " + message)
        {
            Field = field;
        }
    }

    public struct SubMeshRecord
    {
        public int VertexCount, IndexCount, VertexOffset, IndexOffset, IndexSize;
    }

    /// <summary>The 92-byte VXWM header.</summary>
    public sealed class ChunkHeader
    {
        public const int Size = 92;
        public const int Compact = 0, Standard = 1;   // layout codes
        public static readonly string[] PassNames = { "opaque", "cutout", "translucent" };

        public int FormatVersion, GeneratorVersion, Cx, Cy, Cz, Layout, Ao, Mesher, VertexStride, TotalSize;
        public readonly SubMeshRecord[] SubMeshes = new SubMeshRecord[3];

        public static ChunkHeader Parse(byte[] data)
        {
            if (data.Length < Size)
                throw new WireFormatException("header", "truncated: need at least 92 bytes, got " + data.Length);
            if (data[0] != 'V' || data[1] != 'X' || data[2] != 'W' || data[3] != 'M')
                throw new WireFormatException("magic", "not VXWM");
            var h = new ChunkHeader();
            h.FormatVersion = U16(data, 4);
            if (h.FormatVersion != 1 && h.FormatVersion != 2)
                throw new WireFormatException("format_version", "expected 1 or 2, got " + h.FormatVersion);
            if (U16(data, 6) != Size) throw new WireFormatException("header_size", "expected 92");
            h.GeneratorVersion = (int)U32(data, 8);
            h.Cx = BitConverter.ToInt32(data, 12);
            h.Cy = BitConverter.ToInt32(data, 16);
            h.Cz = BitConverter.ToInt32(data, 20);
            h.Layout = data[24];
            h.Ao = data[25];
            h.Mesher = data[26];
            h.VertexStride = data[27];
            h.TotalSize = (int)U32(data, 28);
            if (h.Layout > 1)
                throw new WireFormatException("layout", "expected 0 (compact) or 1 (standard), got " + h.Layout);
            if (h.Ao != 4 && h.Ao != 3) throw new WireFormatException("ao", "expected 4 or 3, got " + h.Ao);
            if (h.Mesher > 1)
                throw new WireFormatException("mesher", "expected 0 (culled) or 1 (greedy), got " + h.Mesher);
            int stride = h.Layout == Compact ? 8 : (h.FormatVersion == 1 ? 20 : 24);
            if (h.VertexStride != stride)
                throw new WireFormatException("vertex_stride", "expected " + stride + ", got " + h.VertexStride);
            if (h.TotalSize != data.Length)
                throw new WireFormatException("total_size", "header says " + h.TotalSize + " bytes, payload has "
                    + data.Length);
            long cursor = Size;
            for (int p = 0; p < 3; p++)
            {
                int r = 32 + 20 * p;
                string name = PassNames[p];
                uint vc = U32(data, r), ic = U32(data, r + 4), voff = U32(data, r + 8), ioff = U32(data, r + 12);
                int isz = data[r + 16];
                if (data[r + 17] != 0 || data[r + 18] != 0 || data[r + 19] != 0)
                    throw new WireFormatException(name + ".reserved", "must be zero");
                if (vc % 4 != 0)
                    throw new WireFormatException(name + ".vertex_count", vc + " is not a multiple of 4");
                if (ic != vc / 4 * 6)
                    throw new WireFormatException(name + ".index_count", "expected " + (vc / 4 * 6) + ", got " + ic);
                if ((isz != 2 && isz != 4) || (isz == 2 && vc > 65536))
                    throw new WireFormatException(name + ".index_size", isz + " is not valid for " + vc + " vertices");
                cursor = CheckSection(name + ".vertex_offset", voff, (long)vc * stride, cursor, h.TotalSize);
                cursor = CheckSection(name + ".index_offset", ioff, (long)ic * isz, cursor, h.TotalSize);
                h.SubMeshes[p] = new SubMeshRecord
                {
                    VertexCount = (int)vc, IndexCount = (int)ic,
                    VertexOffset = (int)voff, IndexOffset = (int)ioff, IndexSize = isz,
                };
            }
            return h;
        }

        static long CheckSection(string field, uint offset, long length, long cursor, int total)
        {
            if (offset % 4 != 0 || offset < cursor || offset + length > total)
                throw new WireFormatException(field,
                    offset + " (+" + length + " bytes) is unaligned, overlaps or is out of bounds");
            return offset + length;
        }

        internal static ushort U16(byte[] d, int o) { return (ushort)(d[o] | d[o + 1] << 8); }
        internal static uint U32(byte[] d, int o)
        {
            return (uint)(d[o] | d[o + 1] << 8 | d[o + 2] << 16 | d[o + 3] << 24);
        }
    }

    /// <summary>Standard vertex of format 2 (24 bytes): POSITION Float32 x 3, TEXCOORD0 Float16 x 4 (u, v,
    /// block, packed AO), TEXCOORD1 Float16 x 2 (face, tile). The halves stay raw float16 bits: the GPU reads
    /// them as Float16; Half.ToFloat decodes one on the CPU. Format 1's vertex is the first 20 bytes.</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct StandardVertex
    {
        public float X, Y, Z;
        public ushort U, V, Block, Ao, Face, Tile;
    }

    [StructLayout(LayoutKind.Sequential)]
    public struct StandardVertexV1
    {
        public float X, Y, Z;
        public ushort U, V, Block, Ao;
    }

    /// <summary>Compact vertex (8 bytes): two words unpacked by the shader (docs/wire-format.md).</summary>
    [StructLayout(LayoutKind.Sequential)]
    public struct CompactVertex
    {
        public uint W0, W1;
    }

    /// <summary>IEEE-754 binary16, which .NET Framework / Unity's Mono have no type for.</summary>
    public static class Half
    {
        public static float ToFloat(ushort h)
        {
            int sign = (h >> 15) & 1, exp = (h >> 10) & 0x1F, mant = h & 0x3FF;
            float value;
            if (exp == 0) value = mant * (1f / 16777216f);                     // zero and subnormals: mant * 2^-24
            else if (exp == 31) value = mant == 0 ? float.PositiveInfinity : float.NaN;
            else value = (1f + mant / 1024f) * (float)Math.Pow(2, exp - 15);   // exact: 11 significant bits
            return sign == 1 ? -value : value;
        }
    }

    public static class ChunkMesh
    {
        /// <summary>Outward normal of each face id (POS_X, NEG_X, POS_Y, NEG_Y, POS_Z, NEG_Z).</summary>
        public static readonly Vector3[] FaceNormals =
        {
            new Vector3(1, 0, 0), new Vector3(-1, 0, 0), new Vector3(0, 1, 0),
            new Vector3(0, -1, 0), new Vector3(0, 0, 1), new Vector3(0, 0, -1),
        };

        /// <summary>Build a Unity Mesh from a chunk mesh payload.
        /// normals: add a second vertex stream, NORMAL Float32 x 3, for built-in shaders (from the face
        /// id; a format 1 standard vertex has none, so from the quad's edges).
        /// flipZ: negate z and reverse each triangle, so the world keeps its handedness in Unity (north is
        /// Unity's forward); place the chunk at (32cx, 32cy, -32cz). Without it the data goes in as sent:
        /// front-facing, the world mirrored along z (south is forward); place it at 32 * (cx, cy, cz).
        /// A compact payload is for a custom shader, which also negates z when flipZ is set.</summary>
        public static Mesh Build(byte[] data, bool normals = true, bool flipZ = false)
        {
            ChunkHeader h = ChunkHeader.Parse(data);
            int total = 0, totalIndices = 0;
            bool wide = false;
            foreach (SubMeshRecord s in h.SubMeshes)
            {
                total += s.VertexCount;
                totalIndices += s.IndexCount;
                wide |= s.IndexSize == 4;
            }
            wide |= total > 65535;   // more vertices than a 16-bit Unity mesh may hold: 32-bit indices throughout
            var mesh = new Mesh();
            mesh.name = "chunk " + h.Cx + "," + h.Cy + "," + h.Cz;

            var layout = new System.Collections.Generic.List<VertexAttributeDescriptor>();
            if (h.Layout == ChunkHeader.Compact)
                layout.Add(new VertexAttributeDescriptor(VertexAttribute.TexCoord0, VertexAttributeFormat.UInt32, 2));
            else
            {
                layout.Add(new VertexAttributeDescriptor(VertexAttribute.Position, VertexAttributeFormat.Float32, 3));
                layout.Add(new VertexAttributeDescriptor(VertexAttribute.TexCoord0, VertexAttributeFormat.Float16, 4));
                if (h.FormatVersion >= 2)
                    layout.Add(new VertexAttributeDescriptor(VertexAttribute.TexCoord1, VertexAttributeFormat.Float16,
                        2));
            }
            if (normals)   // stream 1
                layout.Add(new VertexAttributeDescriptor(VertexAttribute.Normal, VertexAttributeFormat.Float32, 3, 1));
            mesh.SetVertexBufferParams(total, layout.ToArray());

            // One vertex buffer: the three sections one after the other; SubMeshDescriptor.baseVertex
            // points each sub-mesh at its own vertices, so the indices stay as sent (local to their sub-mesh).
            if (h.Layout == ChunkHeader.Compact) mesh.SetVertexBufferData(ReadCompact(data, h), 0, 0, total);
            else if (h.FormatVersion >= 2) mesh.SetVertexBufferData(ReadStandard(data, h, flipZ), 0, 0, total);
            else mesh.SetVertexBufferData(ReadStandardV1(data, h, flipZ), 0, 0, total);
            if (normals) mesh.SetVertexBufferData(Normals(data, h, flipZ), 0, 0, total, 1);

            mesh.SetIndexBufferParams(totalIndices, wide ? IndexFormat.UInt32 : IndexFormat.UInt16);
            if (wide) mesh.SetIndexBufferData(ReadIndices32(data, h, flipZ), 0, 0, totalIndices);
            else mesh.SetIndexBufferData(ReadIndices16(data, h, flipZ), 0, 0, totalIndices);

            mesh.subMeshCount = 3;
            var chunkBounds = new Bounds(new Vector3(16, 16, flipZ ? -16 : 16), new Vector3(32, 32, 32));
            int firstVertex = 0, indexStart = 0;
            for (int p = 0; p < 3; p++)
            {
                SubMeshRecord s = h.SubMeshes[p];
                var desc = new SubMeshDescriptor(indexStart, s.IndexCount, MeshTopology.Triangles);
                desc.baseVertex = firstVertex;
                desc.firstVertex = firstVertex;
                desc.vertexCount = s.VertexCount;
                desc.bounds = chunkBounds;
                mesh.SetSubMesh(p, desc, MeshUpdateFlags.DontRecalculateBounds);
                firstVertex += s.VertexCount;
                indexStart += s.IndexCount;
            }
            mesh.bounds = chunkBounds;
            return mesh;
        }

        static int Total(ChunkHeader h)
        {
            return h.SubMeshes[0].VertexCount + h.SubMeshes[1].VertexCount + h.SubMeshes[2].VertexCount;
        }

        // BitConverter reads host byte order: little-endian on every platform Unity targets.
        public static StandardVertex[] ReadStandard(byte[] d, ChunkHeader h, bool flipZ)
        {
            var verts = new StandardVertex[Total(h)];
            int n = 0;
            foreach (SubMeshRecord s in h.SubMeshes)
                for (int i = 0, o = s.VertexOffset; i < s.VertexCount; i++, o += 24, n++)
                {
                    verts[n].X = BitConverter.ToSingle(d, o);
                    verts[n].Y = BitConverter.ToSingle(d, o + 4);
                    verts[n].Z = BitConverter.ToSingle(d, o + 8);
                    if (flipZ) verts[n].Z = -verts[n].Z;
                    verts[n].U = ChunkHeader.U16(d, o + 12);
                    verts[n].V = ChunkHeader.U16(d, o + 14);
                    verts[n].Block = ChunkHeader.U16(d, o + 16);
                    verts[n].Ao = ChunkHeader.U16(d, o + 18);
                    verts[n].Face = ChunkHeader.U16(d, o + 20);
                    verts[n].Tile = ChunkHeader.U16(d, o + 22);
                }
            return verts;
        }

        public static StandardVertexV1[] ReadStandardV1(byte[] d, ChunkHeader h, bool flipZ)
        {
            var verts = new StandardVertexV1[Total(h)];
            int n = 0;
            foreach (SubMeshRecord s in h.SubMeshes)
                for (int i = 0, o = s.VertexOffset; i < s.VertexCount; i++, o += 20, n++)
                {
                    verts[n].X = BitConverter.ToSingle(d, o);
                    verts[n].Y = BitConverter.ToSingle(d, o + 4);
                    verts[n].Z = BitConverter.ToSingle(d, o + 8);
                    if (flipZ) verts[n].Z = -verts[n].Z;
                    verts[n].U = ChunkHeader.U16(d, o + 12);
                    verts[n].V = ChunkHeader.U16(d, o + 14);
                    verts[n].Block = ChunkHeader.U16(d, o + 16);
                    verts[n].Ao = ChunkHeader.U16(d, o + 18);
                }
            return verts;
        }

        public static CompactVertex[] ReadCompact(byte[] d, ChunkHeader h)
        {
            var verts = new CompactVertex[Total(h)];
            int n = 0;
            foreach (SubMeshRecord s in h.SubMeshes)
                for (int i = 0, o = s.VertexOffset; i < s.VertexCount; i++, o += 8, n++)
                {
                    verts[n].W0 = ChunkHeader.U32(d, o);
                    verts[n].W1 = ChunkHeader.U32(d, o + 4);
                }
            return verts;
        }

        /// <summary>Face normals: from the face id (compact bits 18-20, or the standard vertex's TEXCOORD1.x
        /// in format 2); a format 1 standard vertex has no face id, so U x V from the quad's corners 0, 1, 3.</summary>
        public static Vector3[] Normals(byte[] d, ChunkHeader h, bool flipZ)
        {
            var normals = new Vector3[Total(h)];
            int n = 0;
            foreach (SubMeshRecord s in h.SubMeshes)
                for (int i = 0, o = s.VertexOffset; i < s.VertexCount; i++, o += h.VertexStride, n++)
                {
                    Vector3 normal;
                    if (h.Layout == ChunkHeader.Compact) normal = FaceNormals[(ChunkHeader.U32(d, o) >> 18) & 7];
                    else if (h.FormatVersion >= 2)
                        normal = FaceNormals[(int)Math.Round(Half.ToFloat(ChunkHeader.U16(d, o + 20)))];
                    else
                    {
                        int q = o - (i % 4) * h.VertexStride;   // corner 0 of this vertex's quad
                        Vector3 p0 = Position(d, q), p1 = Position(d, q + h.VertexStride);
                        Vector3 p3 = Position(d, q + 3 * h.VertexStride);
                        normal = Vector3.Cross(p1 - p0, p3 - p0).normalized;
                    }
                    if (flipZ) normal.z = -normal.z;
                    normals[n] = normal;
                }
            return normals;
        }

        static Vector3 Position(byte[] d, int o)
        {
            return new Vector3(BitConverter.ToSingle(d, o), BitConverter.ToSingle(d, o + 4),
                BitConverter.ToSingle(d, o + 8));
        }

        static uint Index(byte[] d, ChunkHeader h, int p, int k)
        {
            SubMeshRecord s = h.SubMeshes[p];
            uint i = s.IndexSize == 2 ? ChunkHeader.U16(d, s.IndexOffset + 2 * k)
                : ChunkHeader.U32(d, s.IndexOffset + 4 * k);
            if (i >= s.VertexCount)
                throw new WireFormatException(ChunkHeader.PassNames[p] + ".indices",
                    "index " + i + " >= vertex_count " + s.VertexCount);
            return i;
        }

        // k ^ swap: with flipZ, the 2nd and 3rd index of each triangle trade places (the winding reverses).
        static int Source(int k, bool flipZ)
        {
            if (!flipZ || k % 3 == 0) return k;
            return k % 3 == 1 ? k + 1 : k - 1;
        }

        public static ushort[] ReadIndices16(byte[] d, ChunkHeader h, bool flipZ)
        {
            var indices = new ushort[h.SubMeshes[0].IndexCount + h.SubMeshes[1].IndexCount + h.SubMeshes[2].IndexCount];
            int n = 0;
            for (int p = 0; p < 3; p++)
                for (int k = 0; k < h.SubMeshes[p].IndexCount; k++)
                    indices[n++] = (ushort)Index(d, h, p, Source(k, flipZ));
            return indices;
        }

        public static uint[] ReadIndices32(byte[] d, ChunkHeader h, bool flipZ)
        {
            var indices = new uint[h.SubMeshes[0].IndexCount + h.SubMeshes[1].IndexCount + h.SubMeshes[2].IndexCount];
            int n = 0;
            for (int p = 0; p < 3; p++)
                for (int k = 0; k < h.SubMeshes[p].IndexCount; k++)
                    indices[n++] = Index(d, h, p, Source(k, flipZ));
            return indices;
        }
    }
}
