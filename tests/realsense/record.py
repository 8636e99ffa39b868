#!/usr/bin/env python3
"""Writes a RealSense recording (.db3, rosbag2) of rendered frames with
librealsense's own recorder, through a software device shaped like a D435i:
an "RGB Camera" sensor with an RGB8 colour stream carrying the given
intrinsics, and a "Motion Module" sensor with an accelerometer stream whose
extrinsics to the colour stream are registered.

Usage: record.py <manifest.json>

The manifest (written by tests/realsense.rs):
  out            path of the .db3 to write
  serial         device serial number to register
  width, height, fps
  intrinsics     {fx, fy, cx, cy, distortion: [k1 k2 p1 p2 k3]} (OpenCV pixel
                 convention; librealsense's ppx/ppy use the same one)
  frames         [{file, timestamp_us}]: raw RGB8 files, rows top-down
  color_frames   optional: colour frames stop after this many (the
                 accelerometer goes on): a recording whose colour ends early
  accel          {reading: [x y z] m/s^2 in the accelerometer's frame,
                  readings: optional, one [x y z] per motion sample (frames x
                            per_frame, in order) instead of the constant reading,
                  color_from_accel_rotation: row-major 3x3,
                  per_frame: samples between colour frames}
"""
import json
import sys
import time

import pyrealsense2 as rs


def main(manifest_path):
    with open(manifest_path) as f:
        m = json.load(f)
    w, h, fps = m["width"], m["height"], m["fps"]

    device = rs.software_device()
    device.register_info(rs.camera_info.name, "Intel RealSense D435I (software)")
    device.register_info(rs.camera_info.serial_number, m["serial"])
    device.register_info(rs.camera_info.firmware_version, "5.16.0.1")
    color_sensor = device.add_sensor("RGB Camera")
    motion_sensor = device.add_sensor("Motion Module")

    k = m["intrinsics"]
    intr = rs.intrinsics()
    intr.width, intr.height = w, h
    intr.fx, intr.fy, intr.ppx, intr.ppy = k["fx"], k["fy"], k["cx"], k["cy"]
    intr.model = rs.distortion.brown_conrady
    intr.coeffs = list(k["distortion"])

    vs = rs.video_stream()
    vs.type = rs.stream.color
    vs.index, vs.uid = 0, 1
    vs.width, vs.height, vs.fps, vs.bpp = w, h, fps, 3
    vs.fmt = rs.format.rgb8
    vs.intrinsics = intr
    color_profile = color_sensor.add_video_stream(vs, True)

    acc = m["accel"]
    ms = rs.motion_stream()
    ms.type = rs.stream.accel
    ms.index, ms.uid = 0, 2
    ms.fps = fps * acc["per_frame"]
    ms.fmt = rs.format.motion_xyz32f
    mi = rs.motion_device_intrinsic()
    mi.data = [[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, 0]]
    mi.noise_variances = [0, 0, 0]
    mi.bias_variances = [0, 0, 0]
    ms.intrinsics = mi
    accel_profile = motion_sensor.add_motion_stream(ms, True)

    ext = rs.extrinsics()
    ext.translation = [0.0, 0.0, 0.0]
    # librealsense stores rotation column-major: from-stream -> to-stream.
    r = acc["color_from_accel_rotation"]
    ext.rotation = [r[0], r[3], r[6], r[1], r[4], r[7], r[2], r[5], r[8]]
    accel_profile.register_extrinsics_to(color_profile, ext)
    inv = rs.extrinsics()
    inv.translation = [0.0, 0.0, 0.0]
    inv.rotation = list(r)  # the inverse rotation: the transpose
    color_profile.register_extrinsics_to(accel_profile, inv)

    # Uncompressed: the test compares pixels exactly.
    recorder = rs.recorder(m["out"], device, False)
    color_sensor.open(color_profile)
    motion_sensor.open(accel_profile)
    color_sensor.start(lambda f: None)
    motion_sensor.start(lambda f: None)

    # Playback replays the recorder's arrival times: feed at the frame rate.
    interval_ms = 1000.0 / fps
    start = time.monotonic()
    color_frames = m.get("color_frames", len(m["frames"]))
    for i, fr in enumerate(m["frames"]):
        delay = start + i / fps - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        t_ms = fr["timestamp_us"] / 1000.0
        for j in range(acc["per_frame"]):
            mf = rs.software_motion_frame()
            v = rs.vector()
            if "readings" in acc:
                v.x, v.y, v.z = acc["readings"][i * acc["per_frame"] + j]
            else:
                v.x, v.y, v.z = acc["reading"]
            mf.data = v
            mf.timestamp = t_ms + j * interval_ms / acc["per_frame"]
            mf.domain = rs.timestamp_domain.hardware_clock
            mf.frame_number = i * acc["per_frame"] + j
            mf.profile = accel_profile.as_motion_stream_profile()
            motion_sensor.on_motion_frame(mf)
        if i >= color_frames:
            continue
        with open(fr["file"], "rb") as f:
            pixels = f.read()
        if len(pixels) != w * h * 3:
            sys.exit(f"{fr['file']}: {len(pixels)} bytes, expected {w * h * 3}")
        vf = rs.software_video_frame()
        vf.pixels = pixels
        vf.stride = w * 3
        vf.bpp = 3
        vf.timestamp = t_ms
        vf.domain = rs.timestamp_domain.hardware_clock
        vf.frame_number = i
        vf.profile = color_profile.as_video_stream_profile()
        color_sensor.on_video_frame(vf)

    color_sensor.stop()
    motion_sensor.stop()
    color_sensor.close()
    motion_sensor.close()
    del recorder  # flushes and closes the .db3


if __name__ == "__main__":
    main(sys.argv[1])
