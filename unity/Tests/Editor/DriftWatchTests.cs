using System;
using System.Runtime.InteropServices;
using NUnit.Framework;
using VrParity.Interop;

namespace VrParity.Tests
{
    /// <summary>
    /// The drift watch (issue 17) through VrParityContext and the plain-C# monitor the
    /// calibrator runs: the monitor's logic on hand-made statuses, the native calls on a
    /// fresh context, and a rendered recenter session (scripts/test-csharp.sh writes it
    /// with `vrparity synth --scenario recenter`) fed frame by frame.
    /// </summary>
    [TestFixture]
    public class DriftWatchTests
    {
        private static unsafe VrpWatchStatus Detection(uint count, long atUs, VrpDriftKind kind, float mm)
        {
            var s = new VrpWatchStatus
            {
                state = kind == VrpDriftKind.CameraMoved ? VrpWatchState.Watching : VrpWatchState.Drifted,
                drift = kind == VrpDriftKind.CameraMoved ? 0u : 1u,
                kind = kind,
                detections = count,
                detected_at_us = atUs,
                offset_norm_mm = mm,
                rotation_offset_deg = 2f,
                recalibrate = kind == VrpDriftKind.CameraMoved ? 0u : 1u,
                enabled = 1,
            };
            s.offset_mm[0] = mm;
            return s;
        }

        [Test]
        public void TheStatusHasTheHeadersLayout()
        {
            Assert.AreEqual(120, Marshal.SizeOf(typeof(VrpWatchStatus)));
            Assert.AreEqual(24, (int)Marshal.OffsetOf(typeof(VrpWatchStatus), "detected_at_us"));
            Assert.AreEqual(40, (int)Marshal.OffsetOf(typeof(VrpWatchStatus), "state"));
            Assert.AreEqual(76, (int)Marshal.OffsetOf(typeof(VrpWatchStatus), "offset_mm"));
            Assert.AreEqual(116, (int)Marshal.OffsetOf(typeof(VrpWatchStatus), "learn_frames_needed"));
        }

        [Test]
        public void EachDetectionIsReportedOnceAndANewWatchStartsAfresh()
        {
            var m = new DriftMonitor();
            DriftReport r;
            Assert.IsFalse(m.Poll(new VrpWatchStatus { state = VrpWatchState.Watching, enabled = 1 }, out r));
            Assert.IsFalse(m.IsDrifted);

            Assert.IsTrue(m.Poll(Detection(1, 2500000, VrpDriftKind.CameraMoved, 12f), out r));
            Assert.AreEqual(VrpDriftKind.CameraMoved, r.kind);
            Assert.IsFalse(r.recalibrate);
            Assert.AreEqual(12f, r.offsetXMm);
            Assert.IsFalse(m.Poll(Detection(1, 2500000, VrpDriftKind.CameraMoved, 12f), out r), "reported twice");

            Assert.IsTrue(m.Poll(Detection(2, 3000000, VrpDriftKind.TrackingJump, 36f), out r));
            Assert.AreEqual(VrpDriftKind.TrackingJump, r.kind);
            Assert.IsTrue(r.recalibrate && m.IsDrifted);
            Assert.AreEqual(3000000L, r.detectedAtUs);
            StringAssert.Contains("36.0 mm", r.Describe());
            StringAssert.Contains("recalibrate", r.Describe());
            Assert.IsFalse(m.Poll(Detection(2, 3000000, VrpDriftKind.TrackingJump, 36f), out r));

            // Reset or recalibrated: the count starts again, and so does the monitor.
            Assert.IsFalse(m.Poll(new VrpWatchStatus { state = VrpWatchState.Learning, enabled = 1 }, out r));
            Assert.IsFalse(m.IsDrifted);
            Assert.IsTrue(m.Poll(Detection(1, 9000000, VrpDriftKind.TableMoved, 20f), out r));
            Assert.AreEqual(VrpDriftKind.TableMoved, r.kind);
        }

        [Test]
        public void RecalibratingByItselfIsOffByDefaultAndNeverForACameraMove()
        {
            var jump = DriftReport.From(Detection(1, 1, VrpDriftKind.TrackingJump, 36f));
            var camera = DriftReport.From(Detection(1, 1, VrpDriftKind.CameraMoved, 10f));
            Assert.IsFalse(DriftMonitor.ShouldRecalibrate(jump, false, false));
            Assert.IsTrue(DriftMonitor.ShouldRecalibrate(jump, true, false));
            Assert.IsFalse(DriftMonitor.ShouldRecalibrate(jump, true, true), "already calibrating");
            Assert.IsFalse(DriftMonitor.ShouldRecalibrate(camera, true, false), "the alignment still holds");
        }

        [Test]
        public void TheInspectorTextsSayWhatTheWatchIsDoing()
        {
            StringAssert.Contains("no calibration", DriftMonitor.StateText(new VrpWatchStatus { enabled = 1 }));
            StringAssert.Contains("disabled", DriftMonitor.StateText(new VrpWatchStatus { enabled = 0 }));
            StringAssert.Contains("30 frames", DriftMonitor.StateText(new VrpWatchStatus { state = VrpWatchState.Learning, learn_frames_needed = 30, enabled = 1 }));
            StringAssert.Contains("VR tracking jumped", DriftMonitor.StateText(Detection(1, 1, VrpDriftKind.TrackingJump, 36f)));
            Assert.AreEqual("no frame tested yet", DriftMonitor.ResidualText(new VrpWatchStatus()));
            var s = new VrpWatchStatus { has_residual = 1, residual_mm = 3.24f, residual_deg = 0.5f, current_offset_mm = 1.5f, current_offset_deg = 0.1f, table_seen = 1 };
            Assert.AreEqual("3.2 mm, 0.50° (last frame); 1.5 mm, 0.10° (window)", DriftMonitor.ResidualText(s));
        }

        [Test]
        public void BeforeAnyCalibrationTheWatchIsOffAndTheCallsSayWhy()
        {
            using (var ctx = new VrParityContext())
            {
                var s = ctx.WatchStatus;
                Assert.AreEqual(VrpWatchState.Off, s.state);
                Assert.AreEqual(1u, s.enabled);
                Assert.AreEqual(VrpDriftKind.None, s.kind);
                Assert.Throws<VrParityNoResultException>(() => ctx.ResetWatch());
                ctx.SetWatchEnabled(false);
                Assert.AreEqual(0u, ctx.WatchStatus.enabled);
                ctx.SetWatchEnabled(true);
                Assert.AreEqual(1u, ctx.WatchStatus.enabled);
                DriftReport r;
                Assert.IsFalse(new DriftMonitor().Poll(ctx, out r));
            }
        }

        [Test]
        public void ARenderedRecenterIsReportedOnceAsATrackingJumpWithin10Frames()
        {
            var session = RecordedSession.Load(Fixtures.File("VRPARITY_RECENTER_SESSION", "target/csharp/session-recenter"));
            const int eventFrame = 75;
            using (var ctx = new VrParityContext())
            {
                var player = new SessionPlayer(session);
                player.Configure(ctx);
                var config = ctx.Config;
                config.sample_count = 45;
                ctx.Config = config;
                ctx.BeginCalibration();
                var monitor = new DriftMonitor();
                int reportedAt = -1, reports = 0;
                DriftReport first = default(DriftReport);
                bool watchedBeforeTheEvent = false;
                while (player.Step(ctx))
                {
                    ctx.Flush(10000);
                    ctx.Poll();
                    int frame = player.FramesFed - 1;
                    DriftReport r;
                    if (monitor.Poll(ctx, out r))
                    {
                        Assert.GreaterOrEqual(frame, eventFrame, "reported before the recenter: " + r.Describe());
                        if (reports++ == 0)
                        {
                            reportedAt = frame;
                            first = r;
                        }
                    }
                    watchedBeforeTheEvent |= frame < eventFrame && monitor.Status.state == VrpWatchState.Watching;
                }
                Assert.IsTrue(watchedBeforeTheEvent, "the watch never armed: " + DriftMonitor.StateText(monitor.Status));
                Assert.AreEqual(1, reports, "one event, one report");
                Assert.Less(reportedAt - eventFrame, 10, "flagged at frame " + reportedAt);
                Assert.AreEqual(VrpDriftKind.TrackingJump, first.kind, first.Describe());
                Assert.IsTrue(first.recalibrate);
                Assert.AreEqual(36.1, first.offsetMm, 8.0, first.Describe());
                Assert.AreEqual(2.0, first.rotationDeg, 1.0, first.Describe());
                Assert.IsTrue(monitor.IsDrifted);
                Assert.AreEqual(session.Frames[reportedAt].timestamp_us, first.detectedAtUs);

                ctx.ResetWatch();
                Assert.AreEqual(VrpWatchState.Learning, ctx.WatchStatus.state);
                DriftReport none;
                Assert.IsFalse(monitor.Poll(ctx, out none));
                Assert.IsFalse(monitor.IsDrifted);
            }
        }
    }
}
