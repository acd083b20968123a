/* An engine's render loop reading the hand through libavi_ht (client/include/avi_ht.h): once per
 * display frame take the newest pose, predict OpenXR's 26 joints and their velocities to the
 * frame's display time (here: one frame period ahead), and draw (here: print, once a second). With
 * `both` it reads the two hands of a daemon with `hand = "both"`: one subscriber and one predictor
 * per hand. Build and run (from the repository root):
 *
 *   cargo build --release -p avi-ht-client-c
 *   cc -std=c11 -Iclient/include client/examples/c/render_loop.c -Ltarget/release -lavi_ht \
 *      -Wl,-rpath,$PWD/target/release -o target/render_loop
 *   target/render_loop <left|right|both> --seconds 10 [--prefix headset] [--hz 90]
 *
 * It also compiles as C++ (the header has extern "C").
 */
#define _POSIX_C_SOURCE 200809L /* clock_gettime, nanosleep */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#include "avi_ht.h"

static uint64_t now_ns(void) {
    struct timespec t;
    clock_gettime(CLOCK_MONOTONIC, &t);
    return (uint64_t)t.tv_sec * 1000000000ull + (uint64_t)t.tv_nsec;
}

/* Ages of the poses when read (ms), for the summary; a 10-minute run at 90 Hz fits. */
#define MAX_SAMPLES 65536
static double publish_to_read[MAX_SAMPLES], capture_to_read[MAX_SAMPLES];

static int by_value(const void *a, const void *b) {
    double x = *(const double *)a, y = *(const double *)b;
    return (x > y) - (x < y);
}

static void print_spread(const char *name, double *v, unsigned long n) {
    if (n == 0) { printf(", %s -", name); return; }
    qsort(v, n, sizeof v[0], by_value);
    printf(", %s p50 %.1f / p99 %.1f / max %.1f ms", name, v[(n - 1) / 2], v[(unsigned long)((n - 1) * 0.99 + 0.5)], v[n - 1]);
}

static void sleep_until(uint64_t t_ns) {
    uint64_t now = now_ns();
    if (t_ns <= now) return;
    struct timespec d = {(time_t)((t_ns - now) / 1000000000ull), (long)((t_ns - now) % 1000000000ull)};
    nanosleep(&d, NULL);
}

/* One hand the loop draws: its subscriber, its predictor and its newest pose. */
typedef struct {
    const char *name;
    AviHtSubscriber *poses;
    AviHtPredictor *predictor;
    AviHtHandPose pose;
    int have_pose;
} Hand;

static void close_hands(Hand *hands, int n) {
    for (int h = 0; h < n; h++) {
        avi_ht_subscriber_close(hands[h].poses);
        avi_ht_predictor_free(hands[h].predictor);
    }
}

int main(int argc, char **argv) {
    int both = argc >= 2 && strcmp(argv[1], "both") == 0;
    if (argc < 2 || (!both && strcmp(argv[1], "left") != 0 && strcmp(argv[1], "right") != 0)) {
        fprintf(stderr, "usage: %s <left|right|both> [--seconds S] [--prefix P] [--hz HZ]\n", argv[0]);
        return 2;
    }
    double seconds = 10.0, hz = 90.0;
    const char *prefix = NULL;
    for (int i = 2; i + 1 < argc; i += 2) {
        if (strcmp(argv[i], "--seconds") == 0) seconds = atof(argv[i + 1]);
        else if (strcmp(argv[i], "--prefix") == 0) prefix = argv[i + 1];
        else if (strcmp(argv[i], "--hz") == 0) hz = atof(argv[i + 1]);
        else { fprintf(stderr, "unknown option %s\n", argv[i]); return 2; }
    }
    if (avi_ht_layout_version() != AVI_HT_LAYOUT_VERSION) {
        fprintf(stderr, "libavi_ht reads layout %u, this program was built for %u\n", avi_ht_layout_version(),
                AVI_HT_LAYOUT_VERSION);
        return 1;
    }
    Hand hands[2];
    int n_hands = both ? 2 : 1;
    for (int h = 0; h < n_hands; h++) {
        uint8_t side = both ? (h == 0 ? AVI_HT_HAND_LEFT : AVI_HT_HAND_RIGHT)
                            : (strcmp(argv[1], "left") == 0 ? AVI_HT_HAND_LEFT : AVI_HT_HAND_RIGHT);
        hands[h].name = side == AVI_HT_HAND_LEFT ? "left" : "right";
        hands[h].poses = avi_ht_subscriber_open(prefix, side);
        hands[h].predictor = avi_ht_predictor_new(0); /* the default 50-ms horizon */
        hands[h].have_pose = 0;
        if (hands[h].poses == NULL) {
            fprintf(stderr, "cannot subscribe to the %s hand: %s\n", hands[h].name, avi_ht_last_error());
            close_hands(hands, h + 1);
            return 1;
        }
    }
    AviHtXrJointLocation joints[AVI_HT_NUM_XR_JOINTS];
    AviHtXrJointVelocity velocities[AVI_HT_NUM_XR_JOINTS];
    uint64_t frame_ns = (uint64_t)(1e9 / hz), start = now_ns(), next = start, next_print = start;
    unsigned long frames = 0, new_poses = 0, active_frames = 0, skipped_total = 0, samples = 0;
    while (now_ns() - start < (uint64_t)(seconds * 1e9)) {
        int print = now_ns() >= next_print;
        frames++;
        for (int h = 0; h < n_hands; h++) {
            Hand *hand = &hands[h];
            uint64_t skipped = 0;
            int got = avi_ht_subscriber_latest(hand->poses, &hand->pose, &skipped);
            if (got < 0) {
                fprintf(stderr, "reading the %s hand failed: %s\n", hand->name, avi_ht_last_error());
                close_hands(hands, n_hands);
                return 1;
            }
            if (got == 1) {
                new_poses++;
                skipped_total += skipped;
                uint64_t read_ns = now_ns();
                if (samples < MAX_SAMPLES) {
                    publish_to_read[samples] = (double)(read_ns - hand->pose.publish_time_ns) / 1e6;
                    capture_to_read[samples] = (double)(read_ns - hand->pose.capture_time_ns) / 1e6;
                    samples++;
                }
                avi_ht_predictor_push(hand->predictor, &hand->pose);
                hand->have_pose = 1;
            }
            /* The hand at this frame's display time (an OpenXR engine: predictedDisplayTime). */
            int active =
                hand->have_pose ? avi_ht_predictor_predict(hand->predictor, now_ns() + frame_ns, joints, velocities) : 0;
            if (got == 1 && active >= 1) active_frames++;
            /* ... an engine would draw the 26 joints here, and hide the hand when active is 0 ... */
            if (hand->have_pose && print) {
                const AviHtXrJointLocation *tip = &joints[AVI_HT_XR_INDEX_TIP];
                printf("%s%sframe %lu: %s, index tip (%.3f %.3f %.3f) m flags 0x%llx, radius %.1f mm, "
                       "speed x %.2f m/s, sequence %llu\n",
                       both ? hand->name : "", both ? " " : "", frames,
                       active == 2   ? "beyond horizon"
                       : active == 1 ? "active"
                                     : "hidden",
                       tip->pose.position[0], tip->pose.position[1], tip->pose.position[2],
                       (unsigned long long)tip->location_flags, tip->radius * 1e3,
                       velocities[AVI_HT_XR_INDEX_TIP].linear_velocity[0], (unsigned long long)hand->pose.sequence);
                fflush(stdout);
            }
        }
        if (print) next_print += 1000000000ull;
        next += frame_ns;
        sleep_until(next);
    }
    /* Over every hand read: new poses, active ones and skipped ones are counted per hand. */
    printf("summary: %lu frames at %g Hz, %lu new poses, %lu active, %lu skipped", frames, hz, new_poses, active_frames,
           skipped_total);
    print_spread("publish->read", publish_to_read, samples);
    print_spread("capture->read", capture_to_read, samples);
    printf("\n");
    close_hands(hands, n_hands);
    return 0;
}
