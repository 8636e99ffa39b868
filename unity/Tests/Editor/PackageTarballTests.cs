using System;
using System.Collections.Generic;
using System.Diagnostics;
using System.IO;
using System.Linq;
using System.Runtime.InteropServices;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The installable package: the .tgz of scripts/package-unity.sh, unpacked as
    /// Package Manager does. Every asset has its .meta, GUIDs are unique, each native
    /// library is imported for its platform only, the Linux plugin loads with dlopen
    /// and has this C#'s ABI version, and the manifest and legal files are complete.
    /// </summary>
    [TestFixture]
    public class PackageTarballTests
    {
        private string dir;
        private string package;

        [SetUp]
        public void Unpack()
        {
            string tarball = Fixtures.File("VRPARITY_UNITY_TARBALL", "target/unity-package/com.vrparity.calibration-0.1.0.tgz");
            dir = Path.Combine(Path.GetTempPath(), "vrparity-tgz-" + Guid.NewGuid().ToString("N"));
            Directory.CreateDirectory(dir);
            var tar = Process.Start(new ProcessStartInfo("tar", "-xzf \"" + tarball + "\" -C \"" + dir + "\"") { UseShellExecute = false });
            tar.WaitForExit();
            Assert.AreEqual(0, tar.ExitCode, "tar -xzf " + tarball);
            package = Path.Combine(dir, "package");
            Assert.IsTrue(Directory.Exists(package), "a UPM tarball holds its files under package/");
        }

        [TearDown]
        public void Remove()
        {
            if (dir != null && Directory.Exists(dir))
            {
                Directory.Delete(dir, true);
            }
        }

        [Test]
        public void EveryAssetHasAMetaAndGuidsAreUnique()
        {
            var errors = PackageTests.MetaProblems(package);
            Assert.IsEmpty(errors, string.Join("\n", errors.ToArray()));
        }

        [Test]
        public void TheSourceTreesGuidsAreKept()
        {
            string source = Fixtures.File("VRPARITY_UNITY_PACKAGE", "unity");
            foreach (string meta in Directory.GetFiles(source, "*.meta", SearchOption.AllDirectories))
            {
                string rel = meta.Substring(source.Length).TrimStart('/');
                string packaged = Path.Combine(package, rel);
                Assert.IsTrue(File.Exists(packaged), rel);
                Assert.AreEqual(File.ReadAllText(meta), File.ReadAllText(packaged), rel);
            }
        }

        [Test]
        public void EachNativeLibraryIsImportedForItsPlatformOnly()
        {
            var libraries = Directory.GetFiles(Path.Combine(package, "Plugins"), "*", SearchOption.AllDirectories)
                .Where(p => !p.EndsWith(".meta")).ToList();
            Assert.IsTrue(libraries.Any(p => p.EndsWith("Plugins/Linux/x86_64/libvrparity.so")), "the Linux plugin ships");
            foreach (string lib in libraries)
            {
                string meta = File.ReadAllText(lib + ".meta");
                StringAssert.Contains("PluginImporter:", meta, lib);
                bool linux = lib.Contains("/Plugins/Linux/x86_64/");
                bool windows = lib.Contains("/Plugins/Windows/x86_64/");
                Assert.IsTrue(linux || windows, lib + ": a platform folder with importer settings");
                StringAssert.Contains("OS: " + (linux ? "Linux" : "Windows"), meta, lib);
                StringAssert.Contains("Exclude Linux64: " + (linux ? "0" : "1"), meta, lib);
                StringAssert.Contains("Exclude Win64: " + (linux ? "1" : "0"), meta, lib);
                StringAssert.Contains("Exclude OSXUniversal: 1", meta, lib);
                StringAssert.Contains("Standalone: " + (linux ? "Linux64" : "Win64") + "\n    second:\n      enabled: 1", meta, lib);
            }
        }

        private const int RTLD_NOW = 2;

        [DllImport("libdl.so.2")]
        private static extern IntPtr dlopen(string file, int mode);

        [DllImport("libdl.so.2")]
        private static extern IntPtr dlsym(IntPtr handle, string name);

        [DllImport("libdl.so.2")]
        private static extern IntPtr dlerror();

        [UnmanagedFunctionPointer(CallingConvention.Cdecl)]
        private delegate uint AbiVersion();

        [Test]
        public void ThePackagedPluginLoadsAndHasThisPackagesAbiVersion()
        {
            string so = Path.Combine(package, "Plugins/Linux/x86_64/libvrparity.so");
            IntPtr h = dlopen(so, RTLD_NOW);
            Assert.AreNotEqual(IntPtr.Zero, h, "dlopen: " + Marshal.PtrToStringAnsi(dlerror()));
            IntPtr f = dlsym(h, "vrp_abi_version");
            Assert.AreNotEqual(IntPtr.Zero, f, "vrp_abi_version exported");
            var abi = (AbiVersion)Marshal.GetDelegateForFunctionPointer(f, typeof(AbiVersion));
            Assert.AreEqual(VrpConstants.VRP_ABI_VERSION, abi());
        }

        [Test]
        public void TheManifestAndTheLegalFilesAreComplete()
        {
            var m = Json.Object(Json.Parse(File.ReadAllText(Path.Combine(package, "package.json"))), "package.json");
            Assert.AreEqual("MIT OR Apache-2.0", Json.GetString(m, "license", "package.json"));
            Assert.IsNotEmpty(Json.GetString(Json.Object(Json.Get(m, "author", "package.json"), "author"), "name", "author"));
            foreach (string url in new[] { "documentationUrl", "changelogUrl", "licensesUrl" })
            {
                StringAssert.StartsWith("https://", Json.GetString(m, url, "package.json"), url);
            }
            string license = File.ReadAllText(Path.Combine(package, "LICENSE.md"));
            StringAssert.Contains("Permission is hereby granted, free of charge", license, "the MIT text");
            StringAssert.Contains("TERMS AND CONDITIONS FOR USE, REPRODUCTION, AND DISTRIBUTION", license, "the Apache-2.0 text");
            StringAssert.Contains("## [", File.ReadAllText(Path.Combine(package, "CHANGELOG.md")));
            string notices = File.ReadAllText(Path.Combine(package, "Third Party Notices.md"));
            StringAssert.Contains("## OpenCV", notices);
            StringAssert.Contains("librealsense", notices);
            StringAssert.Contains("zlib", notices, "OpenCV's bundled libraries");
            // Generated from Cargo.lock: a crate the plugin certainly links, with its version.
            StringAssert.IsMatch(@"serde \d+\.\d+\.\d+", notices);
        }
    }
}
