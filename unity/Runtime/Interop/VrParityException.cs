using System;
using System.Text;

namespace VrParity
{
    using VrParity.Interop;

    /// <summary>
    /// A native call returned a status other than OK. <see cref="Exception.Message"/>
    /// is the plugin's own message (<c>vrp_last_error</c>: the function and the
    /// argument at fault); <see cref="Status"/> the code.
    /// </summary>
    public class VrParityException : Exception
    {
        public VrpStatus Status { get; private set; }

        public VrParityException(VrpStatus status, string message) : base(message)
        {
            Status = status;
        }

        /// <summary>The exception type for <paramref name="status"/>, carrying <paramref name="message"/>.</summary>
        public static VrParityException Create(VrpStatus status, string message)
        {
            switch (status)
            {
                case VrpStatus.NullPointer: return new VrParityNullPointerException(message);
                case VrpStatus.InvalidArgument: return new VrParityArgumentException(status, message);
                case VrpStatus.NotFinite: return new VrParityNotFiniteException(message);
                case VrpStatus.NotUnitQuaternion: return new VrParityNotUnitQuaternionException(message);
                case VrpStatus.Busy: return new VrParityBusyException(message);
                case VrpStatus.NoResult: return new VrParityNoResultException(message);
                case VrpStatus.NotEnoughSamples: return new VrParityNotEnoughSamplesException(message);
                case VrpStatus.CalibrationFailed: return new VrParityCalibrationFailedException(status, message);
                case VrpStatus.BufferTooSmall: return new VrParityBufferTooSmallException(message);
                case VrpStatus.InvalidConfig: return new VrParityConfigException(message);
                case VrpStatus.CameraNotSet: return new VrParityCameraNotSetException(message);
                case VrpStatus.Timeout: return new VrParityTimeoutException(message);
                case VrpStatus.IoError: return new VrParityIoException(message);
                case VrpStatus.BadFile: return new VrParityBadFileException(message);
                case VrpStatus.NotSupported: return new VrParityNotSupportedException(message);
                case VrpStatus.Panic: return new VrParityPanicException(message);
                case VrpStatus.Internal: return new VrParityInternalException(message);
                default: return new VrParityException(status, message);
            }
        }

        /// <summary>Throws unless <paramref name="status"/> is OK; the message comes from the context.</summary>
        public static void Check(VrpStatus status, ContextHandle ctx)
        {
            if (status != VrpStatus.Ok)
            {
                throw Create(status, LastError(ctx, status));
            }
        }

        /// <summary>Throws unless OK, for calls without a context (no message to fetch).</summary>
        public static void CheckNoContext(VrpStatus status, string function)
        {
            if (status != VrpStatus.Ok)
            {
                throw Create(status, function + ": " + StatusName(status));
            }
        }

        public static string StatusName(VrpStatus status)
        {
            return Utf8.FromStatic(NativeMethods.vrp_status_name((uint)status)) ?? status.ToString();
        }

        /// <summary>The context's last error, as the exceptions carry it (for tests and logs).</summary>
        public static string LastErrorForTests(ContextHandle ctx)
        {
            return LastError(ctx, VrpStatus.Ok);
        }

        /// <summary>The context's last error message (allocates: error path only).</summary>
        internal static string LastError(ContextHandle ctx, VrpStatus status)
        {
            UIntPtr needed;
            var s = NativeMethods.vrp_last_error(ctx, null, UIntPtr.Zero, out needed);
            if (s != VrpStatus.Ok && s != VrpStatus.BufferTooSmall)
            {
                return StatusName(status);
            }
            var buf = new byte[(int)needed.ToUInt32()];
            s = NativeMethods.vrp_last_error(ctx, buf, new UIntPtr((uint)buf.Length), out needed);
            var message = Utf8.FromNulTerminated(buf);
            return message.Length == 0 ? StatusName(status) : message;
        }
    }

    /// <summary>An argument was rejected: INVALID_ARGUMENT, or a subclass for NULL_POINTER, NOT_FINITE, NOT_UNIT_QUATERNION.</summary>
    public class VrParityArgumentException : VrParityException
    {
        public VrParityArgumentException(VrpStatus status, string message) : base(status, message) { }
    }

    public sealed class VrParityNullPointerException : VrParityArgumentException
    {
        public VrParityNullPointerException(string message) : base(VrpStatus.NullPointer, message) { }
    }

    public sealed class VrParityNotFiniteException : VrParityArgumentException
    {
        public VrParityNotFiniteException(string message) : base(VrpStatus.NotFinite, message) { }
    }

    public sealed class VrParityNotUnitQuaternionException : VrParityArgumentException
    {
        public VrParityNotUnitQuaternionException(string message) : base(VrpStatus.NotUnitQuaternion, message) { }
    }

    /// <summary>BUSY: not allowed while a calibration is collecting.</summary>
    public sealed class VrParityBusyException : VrParityException
    {
        public VrParityBusyException(string message) : base(VrpStatus.Busy, message) { }
    }

    /// <summary>NO_RESULT: no calibration has converged yet.</summary>
    public sealed class VrParityNoResultException : VrParityException
    {
        public VrParityNoResultException(string message) : base(VrpStatus.NoResult, message) { }
    }

    /// <summary>CALIBRATION_FAILED, or its subclass for NOT_ENOUGH_SAMPLES.</summary>
    public class VrParityCalibrationFailedException : VrParityException
    {
        public VrParityCalibrationFailedException(VrpStatus status, string message) : base(status, message) { }
    }

    public sealed class VrParityNotEnoughSamplesException : VrParityCalibrationFailedException
    {
        public VrParityNotEnoughSamplesException(string message) : base(VrpStatus.NotEnoughSamples, message) { }
    }

    public sealed class VrParityBufferTooSmallException : VrParityException
    {
        public VrParityBufferTooSmallException(string message) : base(VrpStatus.BufferTooSmall, message) { }
    }

    /// <summary>INVALID_CONFIG: the configuration was rejected.</summary>
    public sealed class VrParityConfigException : VrParityException
    {
        public VrParityConfigException(string message) : base(VrpStatus.InvalidConfig, message) { }
    }

    /// <summary>CAMERA_NOT_SET: a frame was fed before the camera was set.</summary>
    public sealed class VrParityCameraNotSetException : VrParityException
    {
        public VrParityCameraNotSetException(string message) : base(VrpStatus.CameraNotSet, message) { }
    }

    /// <summary>TIMEOUT: a waiting call gave up.</summary>
    public sealed class VrParityTimeoutException : VrParityException
    {
        public VrParityTimeoutException(string message) : base(VrpStatus.Timeout, message) { }
    }

    /// <summary>IO_ERROR: a file or folder could not be read or written; the message names it and the system's reason.</summary>
    public sealed class VrParityIoException : VrParityException
    {
        public VrParityIoException(string message) : base(VrpStatus.IoError, message) { }
    }

    /// <summary>BAD_FILE: a file is not a valid vrparity file (corrupt, truncated, newer); nothing was changed.</summary>
    public sealed class VrParityBadFileException : VrParityException
    {
        public VrParityBadFileException(string message) : base(VrpStatus.BadFile, message) { }
    }

    /// <summary>NOT_SUPPORTED: this build of the plugin lacks the feature asked for (e.g. RealSense support).</summary>
    public sealed class VrParityNotSupportedException : VrParityException
    {
        public VrParityNotSupportedException(string message) : base(VrpStatus.NotSupported, message) { }
    }

    /// <summary>PANIC: a bug in the plugin was caught at the boundary; the context stays usable.</summary>
    public sealed class VrParityPanicException : VrParityException
    {
        public VrParityPanicException(string message) : base(VrpStatus.Panic, message) { }
    }

    public sealed class VrParityInternalException : VrParityException
    {
        public VrParityInternalException(string message) : base(VrpStatus.Internal, message) { }
    }

    internal static class Utf8
    {
        /// <summary>A string as the NUL-terminated UTF-8 bytes a <c>const char *</c> parameter takes.</summary>
        public static byte[] ToNulTerminated(string s, string parameter)
        {
            if (s == null)
            {
                throw new ArgumentNullException(parameter);
            }
            if (s.IndexOf('\0') >= 0)
            {
                throw new ArgumentException(parameter + " contains a NUL character", parameter);
            }
            int n = Encoding.UTF8.GetByteCount(s);
            var bytes = new byte[n + 1];
            Encoding.UTF8.GetBytes(s, 0, s.Length, bytes, 0);
            return bytes;
        }

        public static string FromNulTerminated(byte[] buf)
        {
            int n = Array.IndexOf(buf, (byte)0);
            if (n < 0)
            {
                n = buf.Length;
            }
            return Encoding.UTF8.GetString(buf, 0, n);
        }

        public static unsafe string FromStatic(IntPtr p)
        {
            if (p == IntPtr.Zero)
            {
                return null;
            }
            byte* b = (byte*)p;
            int n = 0;
            while (b[n] != 0)
            {
                n++;
            }
            return new string((sbyte*)b, 0, n, Encoding.UTF8);
        }
    }

    /// <summary>
    /// The native library could not be loaded (or is too old to have the ABI check):
    /// one message naming the file, where it goes and what it needs, instead of the
    /// runtime's "&lt;unknown assembly&gt;" text.
    /// </summary>
    public sealed class VrParityLibraryNotFoundException : DllNotFoundException
    {
        public VrParityLibraryNotFoundException(Exception inner) : base(MessageFor(inner), inner)
        {
        }

        public static string MessageFor(Exception inner)
        {
            bool windows = Environment.OSVersion.Platform == PlatformID.Win32NT;
            string file = windows ? Config.DllName + ".dll" : "lib" + Config.DllName + ".so";
            var m = new StringBuilder();
            if (inner is EntryPointNotFoundException)
            {
                m.Append("the native library ").Append(file).Append(" was loaded but has no vrp_abi_version: it is older than this package; ");
            }
            else
            {
                m.Append("the native library ").Append(file).Append(" could not be loaded; ");
            }
            if (windows)
            {
                m.Append("it belongs in the package's Plugins/Windows/x86_64 (built by scripts/build-unity-plugin.sh), with realsense2.dll beside it " +
                         "for a RealSense build. After replacing it, restart the Editor: Windows keeps a loaded DLL locked and Unity never unloads it.");
            }
            else
            {
                m.Append("it belongs in the package's Plugins/Linux/x86_64 (the .tgz from scripts/package-unity.sh ships it); it needs only glibc 2.35 or newer, " +
                         "and librealsense2.so beside it for a RealSense build. After replacing it, restart the Editor: Unity never unloads a native plugin.");
            }
            m.Append(" (").Append(inner.GetType().Name).Append(": ").Append(inner.Message).Append(")");
            return m.ToString();
        }
    }
}
