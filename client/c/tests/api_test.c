/* Driven by client/c/tests/c_api.rs: the C library's calls and error paths, against poses the
 * test publishes. argv[1]: the service prefix. Prints "ready", waits for a line on stdin (the
 * test has published five poses), then checks what it reads. Exit 0: every check held. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "avi_ht.h"

#define CHECK(cond)                                                                  \
    do {                                                                             \
        if (!(cond)) {                                                               \
            fprintf(stderr, "check failed at line %d: %s (last error: %s)\n", __LINE__, #cond, \
                    avi_ht_last_error());                                            \
            return 1;                                                                \
        }                                                                            \
    } while (0)

int main(int argc, char **argv) {
    CHECK(argc == 2);
    CHECK(avi_ht_layout_version() == AVI_HT_LAYOUT_VERSION);
    CHECK(strlen(avi_ht_version()) > 0);

    /* Bad arguments: NULL or -1, with a message that names the problem. */
    CHECK(avi_ht_subscriber_open(argv[1], 7) == NULL);
    CHECK(strstr(avi_ht_last_error(), "hand 7 is neither") != NULL);
    AviHtHandPose pose;
    CHECK(avi_ht_subscriber_latest(NULL, &pose, NULL) == -1);
    CHECK(strstr(avi_ht_last_error(), "the subscriber is NULL") != NULL);
    CHECK(avi_ht_joint_locations(NULL, NULL) == -1);
    CHECK(strstr(avi_ht_last_error(), "the pose is NULL") != NULL);
    avi_ht_subscriber_close(NULL);

    AviHtSubscriber *s = avi_ht_subscriber_open(argv[1], AVI_HT_HAND_RIGHT);
    CHECK(s != NULL);
    CHECK(avi_ht_subscriber_try_receive(s, NULL) == -1);
    CHECK(strstr(avi_ht_last_error(), "the output pose is NULL") != NULL);
    CHECK(avi_ht_subscriber_latest(s, &pose, NULL) == 0);
    printf("ready\n");
    fflush(stdout);
    char line[16];
    CHECK(fgets(line, sizeof line, stdin) != NULL);

    /* Five poses came: the newest, four skipped. */
    uint64_t skipped = 99;
    CHECK(avi_ht_subscriber_try_receive(s, NULL) == -1); /* refused before receiving: nothing lost */
    CHECK(avi_ht_subscriber_latest(s, &pose, &skipped) == 1);
    CHECK(pose.sequence == 4 && skipped == 4);
    CHECK(avi_ht_subscriber_latest(s, &pose, &skipped) == 0);
    CHECK(pose.layout_version == AVI_HT_LAYOUT_VERSION && pose.hand_side == 1);
    /* The test published on CLOCK_MONOTONIC ("now" plus up to 64 ms): the library reads the same clock. */
    uint64_t now = avi_ht_monotonic_ns();
    CHECK(now + 100000000ull > pose.capture_time_ns && now < pose.capture_time_ns + 10000000000ull);

    AviHtXrJointLocation joints[AVI_HT_NUM_XR_JOINTS];
    CHECK(avi_ht_joint_locations(&pose, joints) == 1);
    for (int j = 0; j < AVI_HT_NUM_XR_JOINTS; j++) {
        CHECK(joints[j].location_flags == 0xF);
        CHECK(fabsf(joints[j].pose.position[0] - 0.001f * (float)j) < 1e-6f);
        CHECK(fabsf(joints[j].radius - 0.01f) < 1e-6f);
    }
    /* Velocities: joint 10 moved 8 mm in x over 16 ms between the poses 3 and 4. */
    AviHtHandPose earlier = pose;
    earlier.capture_time_ns -= 16000000;
    earlier.xr_joint_position_mm[AVI_HT_XR_INDEX_TIP][0] -= 8.0f;
    AviHtXrJointVelocity v[AVI_HT_NUM_XR_JOINTS];
    CHECK(avi_ht_joint_velocities(&earlier, &pose, v) == 0);
    CHECK(v[AVI_HT_XR_INDEX_TIP].velocity_flags == 0x3);
    CHECK(fabsf(v[AVI_HT_XR_INDEX_TIP].linear_velocity[0] - 0.5f) < 1e-3f);
    CHECK(avi_ht_joint_velocities(&pose, &earlier, v) == 0 && v[0].velocity_flags == 0); /* out of order */
    /* No hand: inactive, every flag 0. */
    pose.status &= ~AVI_HT_HAND_PRESENT;
    CHECK(avi_ht_joint_locations(&pose, joints) == 0 && joints[AVI_HT_XR_PALM].location_flags == 0);

    /* Prediction: poses 3 and 4 (16 ms apart in the test's publishing) moved nothing, so the
     * joints stay; 20 ms ahead is inside the default horizon, 1 s is beyond it. */
    AviHtPredictor *predictor = avi_ht_predictor_new(0);
    CHECK(avi_ht_predictor_predict(predictor, 0, joints, NULL) == 0); /* nothing pushed yet */
    pose.status |= AVI_HT_HAND_PRESENT;
    CHECK(avi_ht_predictor_push(predictor, &earlier) == 0 && avi_ht_predictor_push(predictor, &pose) == 0);
    CHECK(avi_ht_predictor_predict(predictor, pose.capture_time_ns + 20000000ull, joints, v) == 1);
    /* the index tip moves at 0.5 m/s: 10 mm further in 20 ms */
    CHECK(fabsf(joints[AVI_HT_XR_INDEX_TIP].pose.position[0] - (0.001f * AVI_HT_XR_INDEX_TIP + 0.010f)) < 1e-5f);
    CHECK(avi_ht_predictor_predict(predictor, pose.capture_time_ns + 1000000000ull, joints, NULL) == 2);
    CHECK(joints[AVI_HT_XR_PALM].location_flags == 0x3); /* valid, no longer tracked */
    CHECK(avi_ht_predictor_set_one_euro(predictor, -1.0, 20.0, 1.0) == -1);
    CHECK(strstr(avi_ht_last_error(), "cutoffs must be > 0") != NULL);
    CHECK(avi_ht_predictor_set_one_euro(predictor, 1.0, 20.0, 1.0) == 0);
    CHECK(avi_ht_predictor_push(NULL, &pose) == -1);
    avi_ht_predictor_free(predictor);
    avi_ht_predictor_free(NULL);

    avi_ht_subscriber_close(s);
    printf("all checks passed\n");
    return 0;
}
