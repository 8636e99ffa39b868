using System;
using System.Runtime.InteropServices;

namespace VrParity.Interop
{
    /// <summary>
    /// Owns one native <c>VrpContext</c>. Released exactly once, by
    /// <c>vrp_context_destroy</c> (which also stops the context's threads), when
    /// disposed or finalised; the runtime's reference counting keeps it alive
    /// while a native call is using it.
    /// </summary>
    public sealed class ContextHandle : SafeHandle
    {
        private ContextHandle() : base(IntPtr.Zero, true)
        {
        }

        public override bool IsInvalid
        {
            get { return handle == IntPtr.Zero; }
        }

        protected override bool ReleaseHandle()
        {
            NativeMethods.vrp_context_destroy(handle);
            return true;
        }
    }
}
