using System;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>Small pose helpers for building consistent synthetic inputs.</summary>
    internal static class TestPoses
    {
        public static VrpQuat Yaw(double degrees)
        {
            double half = degrees * Math.PI / 360.0;
            return new VrpQuat(0f, (float)Math.Sin(half), 0f, (float)Math.Cos(half));
        }

        public static VrpPose Pose(float x, float y, float z, VrpQuat q)
        {
            return new VrpPose(new VrpVec3(x, y, z), q);
        }

        public static double[] Rotate(VrpQuat q, double x, double y, double z)
        {
            // v' = v + 2 w (u x v) + 2 u x (u x v), u = (qx, qy, qz)
            double ux = q.x, uy = q.y, uz = q.z, w = q.w;
            double cx = uy * z - uz * y, cy = uz * x - ux * z, cz = ux * y - uy * x;
            double ccx = uy * cz - uz * cy, ccy = uz * cx - ux * cz, ccz = ux * cy - uy * cx;
            return new[] { x + 2 * (w * cx + ccx), y + 2 * (w * cy + ccy), z + 2 * (w * cz + ccz) };
        }

        public static VrpQuat Multiply(VrpQuat a, VrpQuat b)
        {
            return new VrpQuat(
                a.w * b.x + a.x * b.w + a.y * b.z - a.z * b.y,
                a.w * b.y - a.x * b.z + a.y * b.w + a.z * b.x,
                a.w * b.z + a.x * b.y - a.y * b.x + a.z * b.w,
                a.w * b.w - a.x * b.x - a.y * b.y - a.z * b.z);
        }

        public static VrpQuat Conjugate(VrpQuat q)
        {
            return new VrpQuat(-q.x, -q.y, -q.z, q.w);
        }

        public static VrpPose Compose(VrpPose aFromB, VrpPose bFromC)
        {
            var p = Rotate(aFromB.rotation, bFromC.position.x, bFromC.position.y, bFromC.position.z);
            return Pose((float)(p[0] + aFromB.position.x), (float)(p[1] + aFromB.position.y), (float)(p[2] + aFromB.position.z),
                Multiply(aFromB.rotation, bFromC.rotation));
        }

        public static VrpPose Inverse(VrpPose aFromB)
        {
            var qi = Conjugate(aFromB.rotation);
            var p = Rotate(qi, -aFromB.position.x, -aFromB.position.y, -aFromB.position.z);
            return Pose((float)p[0], (float)p[1], (float)p[2], qi);
        }

        /// <summary>Yaw angle (degrees) of a rotation about +Y.</summary>
        public static double YawDegrees(VrpQuat q)
        {
            return 2.0 * Math.Atan2(q.y, q.w) * 180.0 / Math.PI;
        }

        public static double AngleBetweenDegrees(VrpQuat a, VrpQuat b)
        {
            // In double, normalised, and by atan2: acos of a float dot product
            // near 1 cannot resolve less than ~0.04 degrees (one float step
            // below 1), far above the tolerances the tests use.
            double ax = a.x, ay = a.y, az = a.z, aw = a.w;
            double bx = b.x, by = b.y, bz = b.z, bw = b.w;
            double na = Math.Sqrt(ax * ax + ay * ay + az * az + aw * aw);
            double nb = Math.Sqrt(bx * bx + by * by + bz * bz + bw * bw);
            ax /= na; ay /= na; az /= na; aw /= na;
            bx /= nb; by /= nb; bz /= nb; bw /= nb;
            double s = ax * bx + ay * by + az * bz + aw * bw < 0.0 ? -1.0 : 1.0;
            double dx = ax - s * bx, dy = ay - s * by, dz = az - s * bz, dw = aw - s * bw;
            double px = ax + s * bx, py = ay + s * by, pz = az + s * bz, pw = aw + s * bw;
            double diff = Math.Sqrt(dx * dx + dy * dy + dz * dz + dw * dw);
            double sum = Math.Sqrt(px * px + py * py + pz * pz + pw * pw);
            // |a - b| = 2 sin(angle / 4), |a + b| = 2 cos(angle / 4) for unit quaternions.
            return 4.0 * Math.Atan2(diff, sum) * 180.0 / Math.PI;
        }

        public static double Distance(VrpVec3 a, VrpVec3 b)
        {
            double dx = a.x - b.x, dy = a.y - b.y, dz = a.z - b.z;
            return Math.Sqrt(dx * dx + dy * dy + dz * dz);
        }
    }

    /// <summary>
    /// A consistent simulated rig (exact poses, no camera): the true rig pose,
    /// the tracking's offset rig pose, a tripod camera, and the observations the
    /// camera would make. Feeding it through the plain API must recover the true rig.
    /// </summary>
    internal sealed class SimulatedRig
    {
        public VrpPose TrueWorldFromRig = TestPoses.Pose(0.4f, 0f, -0.2f, TestPoses.Yaw(25));
        public VrpPose CurrentWorldFromRig = TestPoses.Pose(-0.3f, 0.05f, 0.6f, TestPoses.Yaw(-40));
        public VrpPose WorldFromCamera = TestPoses.Pose(0f, 1.2f, 2.0f, TestPoses.Yaw(180));
        public VrpConfig Config;

        public SimulatedRig(VrpConfig config)
        {
            Config = config;
            Config.world_from_table_marker = TestPoses.Pose(0f, 0.8f, 0.5f, TestPoses.Yaw(180));
        }

        public VrpPose RigFromCenterEye(int i)
        {
            return TestPoses.Pose(0.02f * (i % 5), 1.6f, 0.01f * (i % 3), TestPoses.Yaw(5 * (i % 4)));
        }

        private VrpPose[] precomputedTable, precomputedHead, precomputedEye;

        /// <summary>Sample i of <see cref="Feed"/> with the poses computed beforehand (no test-side allocation).</summary>
        public void FeedPrecomputed(VrParityContext ctx, int i)
        {
            if (precomputedTable == null)
            {
                precomputedTable = new VrpPose[4];
                precomputedHead = new VrpPose[4];
                precomputedEye = new VrpPose[4];
                for (int k = 0; k < 4; k++)
                {
                    precomputedEye[k] = RigFromCenterEye(k);
                    Observe(precomputedEye[k], out precomputedTable[k], out precomputedHead[k]);
                }
            }
            long t = i * 30000L;
            ctx.FeedVrPose(t - 10000, CurrentWorldFromRig, precomputedEye[i % 4]);
            ctx.FeedObservation(t, precomputedTable[i % 4], precomputedHead[i % 4]);
            ctx.FeedVrPose(t + 10000, CurrentWorldFromRig, precomputedEye[i % 4]);
        }

        public void Observe(VrpPose eye, out VrpPose cameraFromTable, out VrpPose cameraFromHead)
        {
            var worldFromRealHead = TestPoses.Compose(TestPoses.Compose(TrueWorldFromRig, eye), Config.center_eye_from_head_marker);
            var cameraFromWorld = TestPoses.Inverse(WorldFromCamera);
            cameraFromTable = TestPoses.Compose(cameraFromWorld, Config.world_from_table_marker);
            cameraFromHead = TestPoses.Compose(cameraFromWorld, worldFromRealHead);
        }

        /// <summary>Feeds n samples: VR poses at 10 ms steps around each observation.</summary>
        public void Feed(VrParityContext ctx, int n, long t0)
        {
            for (int i = 0; i < n; i++)
            {
                long t = t0 + i * 30000;
                var eye = RigFromCenterEye(i);
                var worldFromRealHead = TestPoses.Compose(TestPoses.Compose(TrueWorldFromRig, eye), Config.center_eye_from_head_marker);
                var cameraFromWorld = TestPoses.Inverse(WorldFromCamera);
                var cameraFromTable = TestPoses.Compose(cameraFromWorld, Config.world_from_table_marker);
                var cameraFromHead = TestPoses.Compose(cameraFromWorld, worldFromRealHead);
                ctx.FeedVrPose(t - 10000, CurrentWorldFromRig, eye);
                ctx.FeedObservation(t, cameraFromTable, cameraFromHead);
                ctx.FeedVrPose(t + 10000, CurrentWorldFromRig, eye);
            }
        }
    }
}
