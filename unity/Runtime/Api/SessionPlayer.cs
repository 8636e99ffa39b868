using System;
using VrParity.Interop;

namespace VrParity
{
    /// <summary>
    /// Feeds a <see cref="RecordedSession"/> to a context in timestamp order, the
    /// way <c>vrparity replay</c> does: before each frame, every VR pose up to the
    /// frame's time and one past it (so the frame's pose can be interpolated).
    /// </summary>
    public sealed class SessionPlayer
    {
        private readonly RecordedSession session;
        private int nextFrame;
        private int nextPose;
        private byte[] lastPixels;

        public SessionPlayer(RecordedSession session)
        {
            if (session == null)
            {
                throw new ArgumentNullException("session");
            }
            this.session = session;
        }

        public RecordedSession Session { get { return session; } }
        public int FramesFed { get { return nextFrame; } }
        public bool Finished { get { return nextFrame >= session.Frames.Count && nextPose >= session.VrPoses.Count; } }

        /// <summary>The pixels of the last frame fed (top-down), for a preview.</summary>
        public PngImage LastFrame { get; private set; }

        /// <summary>Sets the session's camera and markers on <paramref name="ctx"/>, keeping its other settings.</summary>
        public void Configure(VrParityContext ctx)
        {
            ctx.SetCamera(session.Camera);
            ctx.Config = session.ApplyTo(ctx.Config);
        }

        /// <summary>
        /// Feeds the next frame and the VR poses it needs; once the frames ran out,
        /// the remaining VR poses (observations may wait for one). False when all is fed.
        /// </summary>
        public bool Step(VrParityContext ctx)
        {
            if (nextFrame >= session.Frames.Count)
            {
                if (nextPose >= session.VrPoses.Count)
                {
                    return false;
                }
                FeedPose(ctx, nextPose++);
                return true;
            }
            var frame = session.Frames[nextFrame];
            while (nextPose < session.VrPoses.Count
                && (nextPose == 0 || session.VrPoses[nextPose - 1].timestamp_us < frame.timestamp_us))
            {
                FeedPose(ctx, nextPose++);
            }
            var image = session.LoadFrame(nextFrame);
            PixelFormat format = image.Channels == 1 ? PixelFormat.Gray8 : image.Channels == 3 ? PixelFormat.Rgb24 : PixelFormat.Rgba32;
            lastPixels = image.Pixels;
            ctx.FeedFrame(lastPixels, image.Width, image.Height, image.Width * image.Channels, format, frame.timestamp_us);
            LastFrame = image;
            nextFrame++;
            return true;
        }

        private void FeedPose(VrParityContext ctx, int i)
        {
            var p = session.VrPoses[i];
            ctx.FeedVrPose(p.timestamp_us, p.world_from_rig, p.rig_from_center_eye);
        }

        /// <summary>
        /// Replays the whole session into a calibration begun on <paramref name="ctx"/>,
        /// waiting for detection after every frame (so no frame is dropped), until
        /// the calibration stops collecting or the session ends. Blocking: for tests and tools.
        /// </summary>
        public void PlayToEnd(VrParityContext ctx, uint flushTimeoutMs)
        {
            while (Step(ctx))
            {
                ctx.Flush(flushTimeoutMs);
                if (ctx.Status.state != VrpSessionState.Collecting)
                {
                    return;
                }
            }
        }
    }
}
