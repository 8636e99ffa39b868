using System;
using System.IO;
using NUnit.Framework;

namespace VrParity.Tests
{
    /// <summary>
    /// Files the tests need from the repository: the C header and a recorded
    /// synthetic session with the Rust replay's JSON. scripts/test-csharp.sh sets
    /// the environment variables and VRPARITY_REQUIRE_FIXTURES=1, so a missing
    /// file fails there; in a Unity project without them those tests are ignored.
    /// </summary>
    internal static class Fixtures
    {
        public static bool Required
        {
            get { return Environment.GetEnvironmentVariable("VRPARITY_REQUIRE_FIXTURES") == "1"; }
        }

        public static string File(string variable, string relativeToRepo)
        {
            string path = Environment.GetEnvironmentVariable(variable);
            if (string.IsNullOrEmpty(path))
            {
                path = FindUp(relativeToRepo);
            }
            if (path == null || !(System.IO.File.Exists(path) || Directory.Exists(path)))
            {
                string message = string.Format("fixture {0} not found (set {1})", relativeToRepo, variable);
                if (Required)
                {
                    Assert.Fail(message);
                }
                Assert.Ignore(message);
            }
            return path;
        }

        private static string FindUp(string relative)
        {
            // From the test assembly (mono) and from the working directory (a Unity project inside the repository).
            return FindUpFrom(AppDomain.CurrentDomain.BaseDirectory, relative) ?? FindUpFrom(Directory.GetCurrentDirectory(), relative);
        }

        private static string FindUpFrom(string start, string relative)
        {
            var dir = new DirectoryInfo(start);
            while (dir != null)
            {
                string candidate = Path.Combine(dir.FullName, relative);
                if (System.IO.File.Exists(candidate) || Directory.Exists(candidate))
                {
                    return candidate;
                }
                dir = dir.Parent;
            }
            return null;
        }
    }
}
