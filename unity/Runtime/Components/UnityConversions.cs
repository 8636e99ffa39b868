using UnityEngine;
using VrParity.Interop;

namespace VrParity.Unity
{
    /// <summary>Vector3/Quaternion to and from the ABI structs (same layout, same convention: a plain copy).</summary>
    public static class UnityConversions
    {
        public static VrpVec3 ToVrp(Vector3 v)
        {
            return new VrpVec3(v.x, v.y, v.z);
        }

        public static VrpQuat ToVrp(Quaternion q)
        {
            return new VrpQuat(q.x, q.y, q.z, q.w);
        }

        public static Vector3 ToUnity(VrpVec3 v)
        {
            return new Vector3(v.x, v.y, v.z);
        }

        public static Quaternion ToUnity(VrpQuat q)
        {
            return new Quaternion(q.x, q.y, q.z, q.w);
        }

        /// <summary>The world pose of <paramref name="t"/> (<c>world_from_t</c>).</summary>
        public static VrpPose WorldPose(Transform t)
        {
            return new VrpPose(ToVrp(t.position), ToVrp(t.rotation));
        }

        /// <summary><c>a_from_b</c> from the world poses of a and b (scale ignored).</summary>
        public static VrpPose Relative(Transform a, Transform b)
        {
            Quaternion aFromWorld = Quaternion.Inverse(a.rotation);
            return new VrpPose(ToVrp(aFromWorld * (b.position - a.position)), ToVrp(aFromWorld * b.rotation));
        }
    }
}
