/* AVI-HT subscriber library: libavi_ht.so / libavi_ht.a (crate client/c, `cargo build --release
 * -p avi-ht-client-c`). Reads the hand poses avi-htd publishes (docs/ipc.md) in this user's
 * private IPC domain, with the service settings built in, and converts them to OpenXR's hand
 * joints (docs/openxr.md). No iceoryx2 bindings needed.
 *
 *   AviHtSubscriber *s = avi_ht_subscriber_open(NULL, AVI_HT_HAND_RIGHT);
 *   if (!s) { fprintf(stderr, "%s\n", avi_ht_last_error()); ... }
 *   AviHtHandPose pose; uint64_t skipped;
 *   if (avi_ht_subscriber_latest(s, &pose, &skipped) == 1) { ... }   // once per display frame
 *   avi_ht_subscriber_close(s);
 *
 * Every call: a NULL pointer is an error (never a crash); on error it returns -1 (or NULL) and
 * avi_ht_last_error() gives the message on the calling thread. A subscriber is used by one
 * thread at a time. Linking: -lavi_ht (shared), or libavi_ht.a with -lpthread -ldl -lm -lrt.
 */
#ifndef AVI_HT_H
#define AVI_HT_H

#include <stdint.h>

#include "avi_ht_pose.h"

#ifdef __cplusplus
extern "C" {
#endif

#define AVI_HT_HAND_LEFT 0
#define AVI_HT_HAND_RIGHT 1

/* XrSpaceLocationFlags / XrSpaceVelocityFlags bits (the values of openxr.h) */
#define AVI_HT_XR_ORIENTATION_VALID 0x1u
#define AVI_HT_XR_POSITION_VALID 0x2u
#define AVI_HT_XR_ORIENTATION_TRACKED 0x4u
#define AVI_HT_XR_POSITION_TRACKED 0x8u
#define AVI_HT_XR_LINEAR_VELOCITY_VALID 0x1u
#define AVI_HT_XR_ANGULAR_VELOCITY_VALID 0x2u

/* The layouts of XrPosef, XrHandJointLocationEXT and XrHandJointVelocityEXT: copy them into
 * OpenXR's structs as they are. Metres, m/s, rad/s; the rig (headset) frame. */
typedef struct AviHtXrPosef {
    float orientation[4]; /* x, y, z, w */
    float position[3];
} AviHtXrPosef;

typedef struct AviHtXrJointLocation {
    uint64_t location_flags;
    AviHtXrPosef pose;
    float radius;
} AviHtXrJointLocation;

typedef struct AviHtXrJointVelocity {
    uint64_t velocity_flags;
    float linear_velocity[3];
    float angular_velocity[3];
} AviHtXrJointVelocity;

typedef struct AviHtSubscriber AviHtSubscriber;

/* The message of this thread's last failed call ("" if none); valid until its next call. */
const char *avi_ht_last_error(void);
/* The payload layout version this library reads; compare with AVI_HT_LAYOUT_VERSION. */
uint32_t avi_ht_layout_version(void);
const char *avi_ht_version(void);
/* Host CLOCK_MONOTONIC now, ns: the clock of the pose's times (age = now - capture_time_ns). */
uint64_t avi_ht_monotonic_ns(void);

/* prefix: the daemon's [publish] service_prefix, NULL for "headset". hand: AVI_HT_HAND_*.
 * Works before the daemon runs. NULL on error (a daemon of another release included). */
AviHtSubscriber *avi_ht_subscriber_open(const char *prefix, uint8_t hand);
void avi_ht_subscriber_close(AviHtSubscriber *subscriber);

/* 1: a pose was written to *out; 0: none unread; -1: error. */
/* The newest unread pose; *skipped (may be NULL) = older unread ones dropped. A render loop's call. */
int avi_ht_subscriber_latest(AviHtSubscriber *subscriber, AviHtHandPose *out, uint64_t *skipped);
/* The oldest unread pose: every pose in order (a recorder, a filter). */
int avi_ht_subscriber_try_receive(AviHtSubscriber *subscriber, AviHtHandPose *out);
/* Sleeps until a pose is published or timeout_ms passes (a signal ends the sleep early). */
int avi_ht_subscriber_wait(AviHtSubscriber *subscriber, uint32_t timeout_ms, AviHtHandPose *out);

/* OpenXR's 26 joints of a pose into out[AVI_HT_NUM_XR_JOINTS]: 1 the hand is active (isActive),
 * 0 not (every flag 0: hide it), -1 error. */
int avi_ht_joint_locations(const AviHtHandPose *pose, AviHtXrJointLocation out[AVI_HT_NUM_XR_JOINTS]);
/* Velocities between two poses of one hand (earlier first) into out[AVI_HT_NUM_XR_JOINTS];
 * flags 0 where there is none (no hand, out of order, more than 100 ms apart). 0 ok, -1 error. */
int avi_ht_joint_velocities(const AviHtHandPose *earlier, const AviHtHandPose *later,
                            AviHtXrJointVelocity out[AVI_HT_NUM_XR_JOINTS]);

/* Prediction (docs/openxr.md, "Prediction"): the joints at a requested instant, carried from the
 * newest pose pushed with the velocities of the last two, at most a horizon ahead. */
typedef struct AviHtPredictor AviHtPredictor;
/* horizon_ns 0: the default, 50 ms. Never NULL. */
AviHtPredictor *avi_ht_predictor_new(uint64_t horizon_ns);
void avi_ht_predictor_free(AviHtPredictor *predictor);
/* Optional One Euro smoothing of the joints' positions: cutoff at rest (Hz, e.g. 1), its rise
 * with speed (per m/s, e.g. 20), the speed's cutoff (Hz, e.g. 1). 0 ok, -1 error. */
int avi_ht_predictor_set_one_euro(AviHtPredictor *predictor, double min_cutoff_hz, double beta,
                                  double derivative_cutoff_hz);
/* Every pose read of this hand, in order (an older one is ignored). 0 ok, -1 error. */
int avi_ht_predictor_push(AviHtPredictor *predictor, const AviHtHandPose *pose);
/* The joints at at_ns (CLOCK_MONOTONIC; an engine's display time) into joints[26], velocities
 * into velocities[26] (may be NULL). 1: active; 2: active but beyond the horizon (the joints stop
 * at it, none is tracked); 0: no hand or no pose yet; -1: error. */
int avi_ht_predictor_predict(const AviHtPredictor *predictor, uint64_t at_ns,
                             AviHtXrJointLocation joints[AVI_HT_NUM_XR_JOINTS],
                             AviHtXrJointVelocity velocities[AVI_HT_NUM_XR_JOINTS]);

#ifdef __cplusplus
}
#endif

#endif
