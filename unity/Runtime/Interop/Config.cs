namespace VrParity.Interop
{
    /// <summary>Where the native plugin is loaded from: the one place naming it.</summary>
    public static class Config
    {
        /// <summary>
        /// Base name of the native library: <c>libvrparity.so</c> on Linux,
        /// <c>vrparity.dll</c> on Windows (Unity and mono add prefix and suffix).
        /// </summary>
        public const string DllName = "vrparity";
    }
}
