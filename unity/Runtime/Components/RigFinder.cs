using System.Collections.Generic;
using UnityEngine;

namespace VrParity.Unity
{
    /// <summary>
    /// Finds the transform a calibration moves above a camera: the XR Origin itself
    /// (not its Camera Offset, whose height XROrigin rewrites on every tracking-origin
    /// update), OVRCameraRig's TrackingSpace, or else the camera's parent. Components
    /// are matched by type name, so neither XR Core Utils nor the Meta SDK is a dependency.
    /// </summary>
    public static class RigFinder
    {
        public static Transform Find(Transform camera, out RigKind kind)
        {
            var path = new List<Transform>();
            var names = new List<string[]>();
            for (var t = camera.parent; t != null; t = t.parent)
            {
                path.Add(t);
                var components = t.GetComponents(typeof(Component));
                var typeNames = new string[components.Length];
                for (int i = 0; i < components.Length; i++)
                {
                    typeNames[i] = components[i] == null ? "" : components[i].GetType().FullName;
                }
                names.Add(typeNames);
            }
            int index = RigChoice.Choose(names, out kind);
            return index < 0 ? null : path[index];
        }
    }
}
