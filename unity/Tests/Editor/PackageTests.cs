using System;
using System.Collections.Generic;
using System.IO;
using System.Linq;
using NUnit.Framework;

namespace VrParity.Tests
{
    /// <summary>The package is installable: manifest, assembly definitions, a .meta for every asset, unique GUIDs.</summary>
    [TestFixture]
    public class PackageTests
    {
        private static string PackageRoot()
        {
            string r = Fixtures.File("VRPARITY_UNITY_PACKAGE", "unity");
            return File.Exists(Path.Combine(r, "package.json")) ? r : Path.GetDirectoryName(r);
        }

        [Test]
        public void ManifestNamesThePackageVersionUnityAndSample()
        {
            var m = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(PackageRoot(), "package.json"))), "package.json");
            StringAssert.IsMatch(@"^com\.[a-z0-9-]+\.[a-z0-9.-]+$", Json.GetString(m, "name", "package.json"));
            StringAssert.IsMatch(@"^\d+\.\d+\.\d+$", Json.GetString(m, "version", "package.json"));
            StringAssert.IsMatch(@"^\d{4}\.\d$", Json.GetString(m, "unity", "package.json"));
            var samples = (List<object>)Json.Get(m, "samples", "package.json");
            foreach (var s in samples)
            {
                string path = Json.GetString(Json.Object(s, "sample"), "path", "sample");
                Assert.IsTrue(Directory.Exists(Path.Combine(PackageRoot(), path)), "sample folder " + path);
            }
        }

        [Test]
        public void EveryAssetHasAMetaWithAUniqueGuidAndNoMetaIsOrphaned()
        {
            var errors = MetaProblems(PackageRoot());
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }

        /// <summary>Assets without a .meta, .meta files without an asset or a valid guid, and repeated guids under <paramref name="root"/>.</summary>
        internal static List<string> MetaProblems(string root)
        {
            var errors = new List<string>();
            var guids = new Dictionary<string, string>();
            foreach (string path in Directory.GetFileSystemEntries(root, "*", SearchOption.AllDirectories).OrderBy(p => p))
            {
                string rel = path.Substring(root.Length).TrimStart('/', '\\');
                // Unity does not import folders ending in ~ (Samples~, Documentation~); the
                // contents of Samples~ are copied into Assets/ with their .meta files.
                var parts = rel.Split('/', '\\');
                if (parts[parts.Length - 1].EndsWith("~") || parts.Any(part => part.EndsWith("~") && part != "Samples~"))
                {
                    continue;
                }
                if (path.EndsWith(".meta"))
                {
                    string asset = path.Substring(0, path.Length - 5);
                    if (!File.Exists(asset) && !Directory.Exists(asset))
                    {
                        errors.Add(rel + ": .meta without its asset");
                    }
                    var line = File.ReadAllLines(path).FirstOrDefault(l => l.StartsWith("guid: "));
                    if (line == null || !System.Text.RegularExpressions.Regex.IsMatch(line, "^guid: [0-9a-f]{32}$"))
                    {
                        errors.Add(rel + ": no valid guid line");
                        continue;
                    }
                    string other;
                    if (guids.TryGetValue(line, out other))
                    {
                        errors.Add(rel + ": same guid as " + other);
                    }
                    guids[line] = rel;
                }
                else if (!File.Exists(path + ".meta"))
                {
                    errors.Add(rel + ": no .meta (run scripts/unity-meta.sh)");
                }
            }
            return errors;
        }

        [Test]
        public void AssemblyDefinitionsSeparateThePlainApiFromUnity()
        {
            string root = PackageRoot();
            var core = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(root, "Runtime/VrParity.asmdef"))), "VrParity.asmdef");
            Assert.AreEqual("VrParity", Json.GetString(core, "name", "asmdef"));
            Assert.AreEqual(true, core["noEngineReferences"], "the plain API must not see UnityEngine");
            Assert.AreEqual(true, core["allowUnsafeCode"]);
            var unity = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(root, "Runtime/Components/VrParity.Unity.asmdef"))), "VrParity.Unity.asmdef");
            CollectionAssert.Contains((List<object>)unity["references"], "VrParity");
            var editor = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(root, "Editor/VrParity.Editor.asmdef"))), "VrParity.Editor.asmdef");
            CollectionAssert.AreEqual(new object[] { "Editor" }, (List<object>)editor["includePlatforms"]);
            var tests = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(root, "Tests/Editor/VrParity.Tests.asmdef"))), "VrParity.Tests.asmdef");
            CollectionAssert.Contains((List<object>)tests["precompiledReferences"], "nunit.framework.dll");
            // And the compiled plain API indeed references no Unity assembly.
            foreach (var r in typeof(VrParityContext).Assembly.GetReferencedAssemblies())
            {
                StringAssert.DoesNotStartWith("Unity", r.Name);
            }
        }
    }
}
