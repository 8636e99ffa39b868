using System;
using System.Collections.Generic;
using System.IO;
using System.Linq;
using System.Reflection;
using System.Runtime.CompilerServices;
using System.Runtime.InteropServices;
using System.Text.RegularExpressions;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// Parses include/vrparity.h and compares every function, struct, enum and
    /// #define with the C# interop declarations, both ways: a function or field
    /// added, removed, renamed, reordered or retyped on either side fails.
    /// </summary>
    [TestFixture]
    public class HeaderTests
    {
        private sealed class CField
        {
            public string Type;
            public string Name;
            public int ArrayLength; // 0: not an array
        }

        private sealed class CFunction
        {
            public string ReturnType;
            public string Name;
            public List<CField> Params = new List<CField>();
        }

        private sealed class Header
        {
            public Dictionary<string, long> Defines = new Dictionary<string, long>();
            public Dictionary<string, Dictionary<string, long>> Enums = new Dictionary<string, Dictionary<string, long>>();
            public Dictionary<string, string> Aliases = new Dictionary<string, string>();
            public Dictionary<string, List<CField>> Structs = new Dictionary<string, List<CField>>();
            public List<string> Opaque = new List<string>();
            public List<CFunction> Functions = new List<CFunction>();
        }

        private static Header header;

        private static Header Parsed
        {
            get
            {
                if (header == null)
                {
                    header = Parse(File.ReadAllText(Fixtures.File("VRPARITY_HEADER", "include/vrparity.h")));
                }
                return header;
            }
        }

        private static string Normalize(string type)
        {
            type = Regex.Replace(type, @"\bstruct\s+", "");
            type = Regex.Replace(type, @"\s*\*", " *");
            type = Regex.Replace(type, @"\*\s+\*", "**");
            return Regex.Replace(type, @"\s+", " ").Trim();
        }

        private static CField ParseDeclaration(string decl)
        {
            decl = decl.Trim();
            var m = Regex.Match(decl, @"^(.*?)(\w+)\s*(?:\[(\d+)\])?$", RegexOptions.Singleline);
            if (!m.Success)
            {
                throw new FormatException("cannot parse declaration '" + decl + "'");
            }
            return new CField
            {
                Type = Normalize(m.Groups[1].Value),
                Name = m.Groups[2].Value,
                ArrayLength = m.Groups[3].Success ? int.Parse(m.Groups[3].Value) : 0,
            };
        }

        private static Header Parse(string text)
        {
            var h = new Header();
            text = Regex.Replace(text, @"/\*.*?\*/", " ", RegexOptions.Singleline);
            text = Regex.Replace(text, @"//[^\n]*", " ");
            foreach (Match m in Regex.Matches(text, @"^\s*#define\s+(\w+)\s+(-?\d+)\s*$", RegexOptions.Multiline))
            {
                h.Defines.Add(m.Groups[1].Value, long.Parse(m.Groups[2].Value));
            }
            text = Regex.Replace(text, @"^\s*#[^\n]*", " ", RegexOptions.Multiline);
            text = text.Replace("extern \"C\" {", " ").Replace("}  ", "} ");

            foreach (Match m in Regex.Matches(text, @"\benum\s+(\w+)[^{;]*\{([^}]*)\}\s*;"))
            {
                var members = new Dictionary<string, long>();
                foreach (string item in m.Groups[2].Value.Split(','))
                {
                    if (item.Trim().Length == 0)
                    {
                        continue;
                    }
                    var mm = Regex.Match(item, @"^\s*(\w+)\s*=\s*(-?\d+)\s*$");
                    Assert.IsTrue(mm.Success, "enum {0}: cannot parse member '{1}' (give every value explicitly)", m.Groups[1].Value, item.Trim());
                    members.Add(mm.Groups[1].Value, long.Parse(mm.Groups[2].Value));
                }
                h.Enums.Add(m.Groups[1].Value, members);
            }
            foreach (Match m in Regex.Matches(text, @"\btypedef\s+struct\s+(\w+)\s*\{([^}]*)\}\s*(\w+)\s*;"))
            {
                Assert.AreEqual(m.Groups[1].Value, m.Groups[3].Value, "typedef struct name");
                var fields = new List<CField>();
                foreach (string decl in m.Groups[2].Value.Split(';'))
                {
                    if (decl.Trim().Length > 0)
                    {
                        fields.Add(ParseDeclaration(decl));
                    }
                }
                h.Structs.Add(m.Groups[1].Value, fields);
            }
            foreach (Match m in Regex.Matches(text, @"\btypedef\s+struct\s+(\w+)\s+(\w+)\s*;"))
            {
                h.Opaque.Add(m.Groups[1].Value);
            }
            foreach (Match m in Regex.Matches(text, @"\btypedef\s+((?:unsigned\s+)?\w+)\s+(\w+)\s*;"))
            {
                if (m.Groups[1].Value != "struct" && m.Groups[1].Value != "enum")
                {
                    // `typedef uint32_t VrpStatus;` (the C view of a uint32 enum) and plain aliases.
                    h.Aliases[m.Groups[2].Value] = m.Groups[1].Value;
                }
            }
            foreach (Match m in Regex.Matches(text, @"([A-Za-z_][\w\s\*]*?)\b(vrp_\w+)\s*\(([^)]*)\)\s*;"))
            {
                var f = new CFunction { ReturnType = Normalize(m.Groups[1].Value), Name = m.Groups[2].Value };
                string args = m.Groups[3].Value.Trim();
                if (args != "void")
                {
                    foreach (string a in args.Split(','))
                    {
                        f.Params.Add(ParseDeclaration(a));
                    }
                }
                h.Functions.Add(f);
            }
            return h;
        }

        [Test]
        public void HeaderParserFindsTheKnownItems()
        {
            // Guards the parser itself: if it silently found nothing, every comparison below would pass.
            var h = Parsed;
            Assert.IsTrue(h.Functions.Any(f => f.Name == "vrp_get_transform" && f.Params.Count == 3), "vrp_get_transform");
            Assert.IsTrue(h.Structs.ContainsKey("VrpConfig") && h.Structs["VrpConfig"].Count == 8, "VrpConfig");
            Assert.AreEqual(3, h.Structs["VrpCvPose"][0].ArrayLength, "VrpCvPose.rvec[3]");
            Assert.AreEqual(0L, h.Enums["VrpStatus"]["VRP_STATUS_OK"]);
            Assert.AreEqual(6L, h.Defines["VRP_ABI_VERSION"]);
            Assert.AreEqual(12, h.Structs["VrpSessionSettings"].Count, "VrpSessionSettings");
            Assert.AreEqual(4, h.Structs["VrpAccelSample"].Count, "VrpAccelSample");
            Assert.AreEqual(14L, h.Enums["VrpStatus"]["VRP_STATUS_BAD_FILE"]);
            Assert.AreEqual(3L, h.Enums["VrpHint"]["VRP_HINT_STEP_TOWARDS_CAMERA"]);
            Assert.IsTrue(h.Functions.Any(f => f.Name == "vrp_save" && f.Params.Count == 2 && f.Params[1].Type == "const char *"), "vrp_save");
            Assert.AreEqual("uint32_t", h.Aliases["VrpMethod"]);
            CollectionAssert.Contains(h.Opaque, "VrpContext");
            Assert.GreaterOrEqual(h.Functions.Count, 33);
        }

        private static string Primitive(Type t)
        {
            if (t == typeof(void)) return "void";
            if (t == typeof(float)) return "float";
            if (t == typeof(double)) return "double";
            if (t == typeof(byte)) return "uint8_t";
            if (t == typeof(int)) return "int32_t";
            if (t == typeof(uint)) return "uint32_t";
            if (t == typeof(long)) return "int64_t";
            if (t == typeof(ulong)) return "uint64_t";
            if (t == typeof(UIntPtr)) return "size_t";
            return null;
        }

        /// <summary>The C spelling of a C# value type as a field or by-value parameter, or null.</summary>
        private static string ValueSpelling(Type t, string cType)
        {
            string p = Primitive(t);
            if (p != null)
            {
                // A uint32_t typedef (VrpMethod, ...) is a uint in C#.
                string alias;
                if (Parsed.Aliases.TryGetValue(cType, out alias) && alias == p && !Parsed.Enums.ContainsKey(cType))
                {
                    return cType;
                }
                return p;
            }
            if ((t.IsEnum || (t.IsValueType && !t.IsPrimitive)) && t.Namespace == "VrParity.Interop")
            {
                return t.Name;
            }
            return null;
        }

        /// <summary>The C spelling of a P/Invoke parameter or return type.</summary>
        private static string ParamSpelling(MethodInfo method, Type t, ParameterInfo p, string cType)
        {
            if (t.IsByRef)
            {
                Type e = t.GetElementType();
                bool isOut = p != null && p.IsOut;
                if (e == typeof(ContextHandle))
                {
                    return isOut ? "VrpContext **" : null;
                }
                string inner = ValueSpelling(e, cType.TrimEnd('*', ' ').Replace("const ", ""));
                if (inner == null)
                {
                    return null;
                }
                // `ref` is a readable input (`const T *`), `out` a writable output (`T *`).
                return isOut ? inner + " *" : "const " + inner + " *";
            }
            if (t == typeof(ContextHandle))
            {
                return "VrpContext *";
            }
            if (t == typeof(IntPtr))
            {
                // Only two IntPtrs: static strings returned, and the raw pointer in
                // vrp_context_destroy (a SafeHandle cannot be marshalled while it is released).
                if (p == null) return "const char *";
                if (method.Name == "vrp_context_destroy") return "VrpContext *";
                return null;
            }
            if (t == typeof(byte[]))
            {
                // [Out] byte[]: a caller's buffer the plugin writes (`char *`); plain
                // byte[]: a NUL-terminated UTF-8 string it only reads (`const char *`).
                bool written = p != null && p.GetCustomAttributes(typeof(OutAttribute), false).Length > 0;
                return written ? "char *" : "const char *";
            }
            if (t.IsPointer)
            {
                string inner = ValueSpelling(t.GetElementType(), cType.TrimEnd('*', ' ').Replace("const ", ""));
                return inner == null ? null : (cType.StartsWith("const ") ? "const " : "") + inner + " *";
            }
            if (t.IsArray)
            {
                string inner = ValueSpelling(t.GetElementType(), "");
                return inner == null ? null : inner + " *";
            }
            return ValueSpelling(t, cType);
        }

        private static IEnumerable<MethodInfo> PInvokes()
        {
            return typeof(NativeMethods).GetMethods(BindingFlags.Public | BindingFlags.NonPublic | BindingFlags.Static)
                .Where(m => (m.Attributes & MethodAttributes.PinvokeImpl) != 0);
        }

        [Test]
        public void EveryFunctionMatchesTheHeader()
        {
            var errors = new List<string>();
            var csharp = PInvokes().ToDictionary(m => m.Name);
            foreach (var f in Parsed.Functions)
            {
                MethodInfo m;
                if (!csharp.TryGetValue(f.Name, out m))
                {
                    errors.Add(f.Name + ": declared in the header, missing in NativeMethods");
                    continue;
                }
                csharp.Remove(f.Name);
                var dll = (DllImportAttribute)m.GetCustomAttributes(typeof(DllImportAttribute), false).FirstOrDefault();
                if (dll == null || dll.Value != Config.DllName || dll.CallingConvention != CallingConvention.Cdecl)
                {
                    errors.Add(f.Name + ": must be [DllImport(Config.DllName, CallingConvention = Cdecl)]");
                }
                string ret = ParamSpelling(m, m.ReturnType, null, f.ReturnType);
                if (ret != f.ReturnType)
                {
                    errors.Add(string.Format("{0}: returns {1} in C#, {2} in the header", f.Name, ret ?? m.ReturnType.Name, f.ReturnType));
                }
                var ps = m.GetParameters();
                if (ps.Length != f.Params.Count)
                {
                    errors.Add(string.Format("{0}: {1} parameters in C#, {2} in the header", f.Name, ps.Length, f.Params.Count));
                    continue;
                }
                for (int i = 0; i < ps.Length; i++)
                {
                    var c = f.Params[i];
                    string spelled = ParamSpelling(m, ps[i].ParameterType, ps[i], c.Type);
                    if (ps[i].Name != c.Name || spelled != c.Type)
                    {
                        errors.Add(string.Format("{0} parameter {1}: C# '{2} {3}' is C '{4} {5}', header has '{6} {7}'",
                            f.Name, i, ps[i].ParameterType.Name, ps[i].Name, spelled ?? "?", ps[i].Name, c.Type, c.Name));
                    }
                }
            }
            foreach (var extra in csharp.Keys)
            {
                errors.Add(extra + ": declared in NativeMethods, not in the header");
            }
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }

        private static int Align(int offset, int align)
        {
            return (offset + align - 1) / align * align;
        }

        /// <summary>C size and alignment of a field type, from the parsed header.</summary>
        private static void CLayout(string type, out int size, out int align)
        {
            switch (type)
            {
                case "uint8_t": case "char": size = align = 1; return;
                case "int32_t": case "uint32_t": case "float": size = align = 4; return;
                case "int64_t": case "uint64_t": case "double": size = align = 8; return;
            }
            string alias;
            if (Parsed.Aliases.TryGetValue(type, out alias))
            {
                CLayout(alias, out size, out align);
                return;
            }
            List<CField> fields;
            if (Parsed.Structs.TryGetValue(type, out fields))
            {
                int[] offsets;
                StructLayoutOf(fields, out size, out align, out offsets);
                return;
            }
            throw new InvalidOperationException("no layout for C type " + type);
        }

        private static void StructLayoutOf(List<CField> fields, out int size, out int align, out int[] offsets)
        {
            int offset = 0;
            align = 1;
            offsets = new int[fields.Count];
            for (int i = 0; i < fields.Count; i++)
            {
                int s, a;
                CLayout(fields[i].Type, out s, out a);
                offset = Align(offset, a);
                offsets[i] = offset;
                offset += s * Math.Max(1, fields[i].ArrayLength);
                align = Math.Max(align, a);
            }
            size = Align(offset, align);
        }

        private static Type InteropType(string name)
        {
            return typeof(VrpPose).Assembly.GetType("VrParity.Interop." + name);
        }

        [Test]
        public void EveryStructMatchesTheHeaderFieldByFieldAndByteByByte()
        {
            var errors = new List<string>();
            foreach (var entry in Parsed.Structs)
            {
                Type t = InteropType(entry.Key);
                if (t == null || !t.IsValueType)
                {
                    errors.Add(entry.Key + ": struct in the header, missing in VrParity.Interop");
                    continue;
                }
                if (!t.IsLayoutSequential)
                {
                    errors.Add(entry.Key + ": needs [StructLayout(LayoutKind.Sequential)]");
                }
                // The C# fields as C would declare them; struct arrays are spelt name_0 .. name_{N-1}.
                var expected = new List<string>();
                var csharpFields = new List<string>();
                foreach (var c in entry.Value)
                {
                    if (c.ArrayLength == 0)
                    {
                        expected.Add(c.Type + " " + c.Name);
                    }
                    else if (IsPrimitiveC(c.Type))
                    {
                        expected.Add(c.Type + " " + c.Name + "[" + c.ArrayLength + "]");
                    }
                    else
                    {
                        for (int i = 0; i < c.ArrayLength; i++)
                        {
                            expected.Add(c.Type + " " + c.Name + "_" + i);
                        }
                    }
                }
                var fields = t.GetFields(BindingFlags.Instance | BindingFlags.Public | BindingFlags.NonPublic)
                    .OrderBy(f => Marshal.OffsetOf(t, f.Name).ToInt64()).ToArray();
                foreach (var f in fields)
                {
                    var fixedBuffer = (FixedBufferAttribute)f.GetCustomAttributes(typeof(FixedBufferAttribute), false).FirstOrDefault();
                    if (fixedBuffer != null)
                    {
                        csharpFields.Add(Primitive(fixedBuffer.ElementType) + " " + f.Name + "[" + fixedBuffer.Length + "]");
                        continue;
                    }
                    var c = entry.Value.FirstOrDefault(x => x.Name == f.Name || (x.ArrayLength > 0 && f.Name.StartsWith(x.Name + "_")));
                    csharpFields.Add((ValueSpelling(f.FieldType, c == null ? "" : c.Type) ?? f.FieldType.Name) + " " + f.Name);
                }
                if (!expected.SequenceEqual(csharpFields))
                {
                    errors.Add(string.Format("{0}: header fields [{1}], C# fields [{2}]", entry.Key,
                        string.Join(", ", expected.ToArray()), string.Join(", ", csharpFields.ToArray())));
                    continue;
                }
                int size, align;
                int[] offsets;
                StructLayoutOf(entry.Value, out size, out align, out offsets);
                if (Marshal.SizeOf(t) != size)
                {
                    errors.Add(string.Format("{0}: {1} bytes in C#, {2} in C", entry.Key, Marshal.SizeOf(t), size));
                }
                for (int i = 0; i < entry.Value.Count; i++)
                {
                    var c = entry.Value[i];
                    string name = c.ArrayLength > 0 && !IsPrimitiveC(c.Type) ? c.Name + "_0" : c.Name;
                    long offset = Marshal.OffsetOf(t, name).ToInt64();
                    if (offset != offsets[i])
                    {
                        errors.Add(string.Format("{0}.{1}: offset {2} in C#, {3} in C", entry.Key, c.Name, offset, offsets[i]));
                    }
                }
                // Blittable: pinning fails for a struct the marshaller would have to copy.
                try
                {
                    GCHandle.Alloc(Activator.CreateInstance(t), GCHandleType.Pinned).Free();
                }
                catch (ArgumentException)
                {
                    errors.Add(entry.Key + ": not blittable");
                }
            }
            foreach (var t in typeof(VrpPose).Assembly.GetTypes())
            {
                if (t.Namespace == "VrParity.Interop" && t.IsValueType && !t.IsEnum && !t.IsNested && !Parsed.Structs.ContainsKey(t.Name))
                {
                    errors.Add(t.Name + ": struct in VrParity.Interop, not in the header");
                }
            }
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }

        private static bool IsPrimitiveC(string type)
        {
            int s, a;
            if (Parsed.Structs.ContainsKey(type))
            {
                return false;
            }
            CLayout(type, out s, out a);
            return true;
        }

        private static string Screaming(string pascal)
        {
            return Regex.Replace(pascal, @"(?<=[a-z0-9])([A-Z])", "_$1").ToUpperInvariant();
        }

        [Test]
        public void EveryEnumMatchesTheHeader()
        {
            var errors = new List<string>();
            foreach (var entry in Parsed.Enums)
            {
                Type t = InteropType(entry.Key);
                if (t == null || !t.IsEnum)
                {
                    errors.Add(entry.Key + ": enum in the header, missing in VrParity.Interop");
                    continue;
                }
                if (Enum.GetUnderlyingType(t) != typeof(uint))
                {
                    errors.Add(entry.Key + ": must be an enum of uint (uint32_t in C)");
                }
                string prefix = Screaming(entry.Key) + "_";
                var csharp = Enum.GetNames(t).ToDictionary(n => prefix + Screaming(n), n => Convert.ToInt64(Enum.Parse(t, n)));
                foreach (var member in entry.Value)
                {
                    long v;
                    if (!csharp.TryGetValue(member.Key, out v))
                    {
                        errors.Add(member.Key + ": missing in C# enum " + entry.Key);
                    }
                    else if (v != member.Value)
                    {
                        errors.Add(string.Format("{0}: {1} in C#, {2} in the header", member.Key, v, member.Value));
                    }
                    csharp.Remove(member.Key);
                }
                foreach (var extra in csharp.Keys)
                {
                    errors.Add(extra + ": in C# enum " + entry.Key + ", not in the header");
                }
            }
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }

        [Test]
        public void EveryDefineMatchesVrpConstants()
        {
            var errors = new List<string>();
            var csharp = typeof(VrpConstants).GetFields(BindingFlags.Public | BindingFlags.Static)
                .Where(f => f.IsLiteral).ToDictionary(f => f.Name, f => Convert.ToInt64(f.GetRawConstantValue()));
            foreach (var d in Parsed.Defines)
            {
                long v;
                if (!csharp.TryGetValue(d.Key, out v))
                {
                    errors.Add(d.Key + ": #define in the header, missing in VrpConstants");
                }
                else if (v != d.Value)
                {
                    errors.Add(string.Format("{0}: {1} in C#, {2} in the header", d.Key, v, d.Value));
                }
                csharp.Remove(d.Key);
            }
            foreach (var extra in csharp.Keys)
            {
                errors.Add(extra + ": in VrpConstants, not in the header");
            }
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }
    }
}
