// AVI-HT hand in Unity through libavi_ht (client/include/avi_ht.h), by P/Invoke.
//
// NOT RUN: these machines have no Unity. It uses only the C library's calls that
// client/c/tests and the C engine sample exercise, with the layouts of docs/ipc.md and
// docs/openxr.md; the frame conversion is docs/engines.md's. Put libavi_ht.so in
// Assets/Plugins/ (Linux player), add this to a GameObject, and give it 26 joint Transforms in
// OpenXR order (XR_HAND_JOINT_PALM_EXT first), e.g. spheres scaled by the joint radius.
using System;
using System.Runtime.InteropServices;
using UnityEngine;

public class AviHtHand : MonoBehaviour
{
    public enum Side : byte { Left = 0, Right = 1 }

    public Side hand = Side.Right;
    public string servicePrefix = "headset";
    public Transform[] joints = new Transform[26];
    public bool scaleByRadius = true;

    const int PoseBytes = 1400;          // sizeof(AviHtHandPose), layout version 2
    const int CaptureTimeOffset = 8;     // AviHtHandPose.capture_time_ns
    const uint LayoutVersion = 2;

    [StructLayout(LayoutKind.Sequential)]
    struct JointLocation                  // AviHtXrJointLocation = XrHandJointLocationEXT, 40 bytes
    {
        public ulong flags;
        public float qx, qy, qz, qw;
        public float px, py, pz;
        public float radius;
    }

    [DllImport("avi_ht")] static extern IntPtr avi_ht_subscriber_open(string prefix, byte hand);
    [DllImport("avi_ht")] static extern void avi_ht_subscriber_close(IntPtr subscriber);
    [DllImport("avi_ht")] static extern int avi_ht_subscriber_latest(IntPtr subscriber, IntPtr pose, out ulong skipped);
    [DllImport("avi_ht")] static extern int avi_ht_joint_locations(IntPtr pose, [Out] JointLocation[] joints);
    [DllImport("avi_ht")] static extern IntPtr avi_ht_last_error();
    [DllImport("avi_ht")] static extern uint avi_ht_layout_version();
    [DllImport("avi_ht")] static extern ulong avi_ht_monotonic_ns();

    IntPtr subscriber = IntPtr.Zero;
    IntPtr pose = IntPtr.Zero;
    readonly JointLocation[] located = new JointLocation[26];

    /// How old the shown pose was when read, ms (capture -> this frame).
    public float PoseAgeMs { get; private set; }

    void OnEnable()
    {
        if (avi_ht_layout_version() != LayoutVersion)
        {
            Debug.LogError($"libavi_ht reads payload layout {avi_ht_layout_version()}, this script {LayoutVersion}");
            enabled = false;
            return;
        }
        subscriber = avi_ht_subscriber_open(servicePrefix, (byte)hand);
        if (subscriber == IntPtr.Zero)
        {
            Debug.LogError("AVI-HT: " + Marshal.PtrToStringAnsi(avi_ht_last_error()));
            enabled = false;
            return;
        }
        pose = Marshal.AllocHGlobal(PoseBytes);
    }

    void OnDisable()
    {
        if (subscriber != IntPtr.Zero) avi_ht_subscriber_close(subscriber);
        if (pose != IntPtr.Zero) Marshal.FreeHGlobal(pose);
        subscriber = IntPtr.Zero;
        pose = IntPtr.Zero;
    }

    void Update()
    {
        // The newest pose, once per rendered frame (try_receive would give the oldest buffered).
        int got = avi_ht_subscriber_latest(subscriber, pose, out ulong skipped);
        if (got < 0) { Debug.LogError("AVI-HT: " + Marshal.PtrToStringAnsi(avi_ht_last_error())); return; }
        if (got == 0) return; // no new pose since the last frame: keep what is shown
        PoseAgeMs = (avi_ht_monotonic_ns() - (ulong)Marshal.ReadInt64(pose, CaptureTimeOffset)) / 1e6f;
        bool active = avi_ht_joint_locations(pose, located) == 1;
        for (int j = 0; j < joints.Length && j < located.Length; j++)
        {
            if (joints[j] == null) continue;
            var l = located[j];
            bool valid = active && (l.flags & 0x3) == 0x3; // ORIENTATION_VALID | POSITION_VALID
            joints[j].gameObject.SetActive(valid);
            if (!valid) continue;
            // Rig (right-handed, y up, z back) to Unity (left-handed, z forward): docs/engines.md.
            joints[j].localPosition = new Vector3(l.px, l.py, -l.pz);
            joints[j].localRotation = new Quaternion(-l.qx, -l.qy, l.qz, l.qw);
            if (scaleByRadius) joints[j].localScale = Vector3.one * (2f * l.radius);
        }
    }
}
