/*
 * Stub of our SenseGlove C shim (drivers/senseglove/shim/sg_shim.h): the same sg_* ABI without SGCore, so the
 * real ctypes binding and SenseGlove driver run in tests. It is loaded in the test's own process, so the test
 * scripts it through the extra stub_sg_* functions below.
 *
 * What it models, and what must hold:
 * - two hands (right = 1, left = 0), each connected or not (connection loss: stub_sg_set_connected);
 * - hand angles in SGCore's layout float[5][3][3] (finger x joint x (pronation, flexion, abduction)), either a
 *   fixed pose or a recorded sequence replayed at a given rate (60 Hz like the Nova) from CLOCK_MONOTONIC;
 *   SGCore's sign convention is modelled as "flexion negative": the fist reference has negative y angles;
 * - sg_set_* queue commands (FFB levels < 0 are ignored and > 1 clamped, as SGCore documents); sg_send applies
 *   the queue to the glove state; every haptic call is logged with a CLOCK_MONOTONIC timestamp;
 * - calls for a disconnected hand fail with SG_ERR_NOT_CONNECTED and change nothing.
 * The constants are repeated here (not included) so the stub builds from this one file; the tests check that
 * the stub exports every function sg_shim.h declares.
 */
#define _GNU_SOURCE
#include <pthread.h>
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include <time.h>

#ifndef SG_SHIM_ABI_VERSION /* a test builds a mismatching stub with -DSG_SHIM_ABI_VERSION=2 */
#define SG_SHIM_ABI_VERSION 1
#endif
#define SG_INIT_SENSECOM_RUNNING 2
#define SG_INIT_STARTED_HERE 1
#define SG_INIT_NOT_RUNNING 0
#define SG_ERR_NOT_CONNECTED (-1)
#define SG_ERR_INVALID_ARG (-2)
#define SG_ERR_SDK (-3)
#define SG_ERR_UNSUPPORTED (-4)
#define SG_POSE_FLAT 0
#define SG_POSE_FIST 1

#define N_ANGLES 45
#define N_LOCATIONS 9
#define LOG_LEN 65536

enum { CALL_FFB = 1, CALL_VIBRO = 2, CALL_SQUEEZE = 3, CALL_SEND = 4, CALL_STOP = 5, CALL_INIT = 6, CALL_DISPOSE = 7 };

typedef struct {
    int64_t stamp_ns;
    int32_t call;
    int32_t right;
    int32_t location;
    int32_t result;
    float values[5];
} stub_sg_record;

typedef struct {
    int connected;
    int supports_squeeze;
    float angles[N_ANGLES];
    float *frames;
    int n_frames;
    double rate_hz;
    int64_t play_start_ns;
    float imu[4];
    float battery;
    float q_ffb[5];
    int q_ffb_set;
    float q_vibro[N_LOCATIONS];
    int q_vibro_mask;
    float q_squeeze;
    int q_squeeze_set;
    float ffb[5];
    float vibro[N_LOCATIONS];
    float squeeze;
    uint64_t angle_reads;
} hand_t;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static hand_t hands[2];
static int init_result = SG_INIT_SENSECOM_RUNNING;
static int started_here = 0;
static stub_sg_record records[LOG_LEN];
static uint64_t record_count = 0;

/* SGCore-like reference poses (radians): a flat hand is all zero; flexion is negative towards a fist. */
static const float FIST_FLEXION[5][3] = {
    {-0.35f, -0.60f, -0.80f}, /* thumb CMC, MCP, IP */
    {-1.40f, -1.60f, -1.10f}, /* index MCP, PIP, DIP */
    {-1.40f, -1.60f, -1.10f},
    {-1.40f, -1.60f, -1.10f},
    {-1.40f, -1.60f, -1.10f},
};

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void log_call(int32_t call, int32_t right, int32_t location, int32_t result, const float *values, int n) {
    stub_sg_record *r = &records[record_count % LOG_LEN];
    memset(r, 0, sizeof(*r));
    r->stamp_ns = now_ns();
    r->call = call;
    r->right = right;
    r->location = location;
    r->result = result;
    for (int i = 0; i < n && i < 5; i++) r->values[i] = values[i];
    record_count++;
}

static hand_t *hand(int32_t right) { return &hands[right ? 1 : 0]; }

static void reset_hand(hand_t *h) {
    free(h->frames);
    memset(h, 0, sizeof(*h));
    h->connected = 1;
    h->supports_squeeze = 1;
    h->imu[0] = 1.0f;
    h->battery = 0.8f;
}

/* ---------------------------------------------------------------- the shim ABI */
int32_t sg_abi_version(void) { return SG_SHIM_ABI_VERSION; }

int32_t sg_init(int32_t start_connect) {
    pthread_mutex_lock(&lock);
    int32_t rc = init_result;
    if (rc == SG_INIT_NOT_RUNNING && start_connect) {
        rc = SG_INIT_STARTED_HERE;
        started_here = 1;
    }
    log_call(CALL_INIT, -1, start_connect, rc, NULL, 0);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_dispose(void) {
    pthread_mutex_lock(&lock);
    int32_t rc = started_here ? 1 : 0;
    started_here = 0;
    log_call(CALL_DISPOSE, -1, 0, rc, NULL, 0);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_connected(int32_t right) {
    pthread_mutex_lock(&lock);
    int32_t c = hand(right)->connected;
    pthread_mutex_unlock(&lock);
    return c ? 1 : 0;
}

int32_t sg_get_hand_angles(int32_t right, float out[5][3][3]) {
    if (!out) return SG_ERR_INVALID_ARG;
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    h->angle_reads++;
    if (!h->connected) {
        pthread_mutex_unlock(&lock);
        return SG_ERR_NOT_CONNECTED;
    }
    const float *src = h->angles;
    if (h->n_frames > 0) {
        double t = (double)(now_ns() - h->play_start_ns) * 1e-9;
        long k = (long)(t * h->rate_hz);
        if (k < 0) k = 0;
        if (k >= h->n_frames) k = h->n_frames - 1;
        src = h->frames + (size_t)k * N_ANGLES;
    }
    memcpy(out, src, sizeof(float) * N_ANGLES);
    pthread_mutex_unlock(&lock);
    return 1;
}

int32_t sg_get_reference_angles(int32_t right, int32_t pose, float out[5][3][3]) {
    (void)right;
    if (!out || (pose != SG_POSE_FLAT && pose != SG_POSE_FIST)) return SG_ERR_INVALID_ARG;
    memset(out, 0, sizeof(float) * N_ANGLES);
    if (pose == SG_POSE_FIST)
        for (int f = 0; f < 5; f++)
            for (int j = 0; j < 3; j++) out[f][j][1] = FIST_FLEXION[f][j];
    return 1;
}

int32_t sg_get_imu(int32_t right, float out_wxyz[4]) {
    if (!out_wxyz) return SG_ERR_INVALID_ARG;
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = h->connected ? 1 : SG_ERR_NOT_CONNECTED;
    if (rc == 1) memcpy(out_wxyz, h->imu, sizeof(h->imu));
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_get_battery(int32_t right, float *out_level) {
    if (!out_level) return SG_ERR_INVALID_ARG;
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = h->connected ? 1 : SG_ERR_NOT_CONNECTED;
    if (rc == 1) *out_level = h->battery;
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_supports_squeeze(int32_t right) {
    pthread_mutex_lock(&lock);
    int32_t s = hand(right)->supports_squeeze;
    pthread_mutex_unlock(&lock);
    return s ? 1 : 0;
}

static float clamp01(float v) { return v < 0.0f ? 0.0f : (v > 1.0f ? 1.0f : v); }

int32_t sg_set_ffb(int32_t right, const float levels[5]) {
    if (!levels) return SG_ERR_INVALID_ARG;
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = h->connected ? 1 : SG_ERR_NOT_CONNECTED;
    if (rc == 1) {
        if (!h->q_ffb_set) memcpy(h->q_ffb, h->ffb, sizeof(h->ffb));
        for (int i = 0; i < 5; i++)
            if (levels[i] >= 0.0f) h->q_ffb[i] = clamp01(levels[i]);
        h->q_ffb_set = 1;
    }
    log_call(CALL_FFB, right, 0, rc, levels, 5);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_set_vibro(int32_t right, int32_t location, float amplitude) {
    float a = amplitude;
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = (location < 1 || location >= N_LOCATIONS) ? SG_ERR_INVALID_ARG
                 : h->connected                           ? 1
                                                          : SG_ERR_NOT_CONNECTED;
    if (rc == 1) {
        h->q_vibro[location] = clamp01(amplitude);
        h->q_vibro_mask |= 1 << location;
    }
    log_call(CALL_VIBRO, right, location, rc, &a, 1);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_set_squeeze(int32_t right, float level) {
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = !h->connected ? SG_ERR_NOT_CONNECTED : !h->supports_squeeze ? SG_ERR_UNSUPPORTED : 1;
    if (rc == 1) {
        h->q_squeeze = clamp01(level);
        h->q_squeeze_set = 1;
    }
    log_call(CALL_SQUEEZE, right, 0, rc, &level, 1);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_send(int32_t right) {
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = h->connected ? 1 : SG_ERR_NOT_CONNECTED;
    if (rc == 1) {
        if (h->q_ffb_set) memcpy(h->ffb, h->q_ffb, sizeof(h->ffb));
        for (int i = 1; i < N_LOCATIONS; i++)
            if (h->q_vibro_mask & (1 << i)) h->vibro[i] = h->q_vibro[i];
        if (h->q_squeeze_set) h->squeeze = h->q_squeeze;
        h->q_ffb_set = h->q_vibro_mask = h->q_squeeze_set = 0;
    }
    log_call(CALL_SEND, right, 0, rc, h->ffb, 5);
    pthread_mutex_unlock(&lock);
    return rc;
}

int32_t sg_stop_haptics(int32_t right) {
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    int32_t rc = h->connected ? 1 : SG_ERR_NOT_CONNECTED;
    if (rc == 1) {
        memset(h->ffb, 0, sizeof(h->ffb));
        memset(h->vibro, 0, sizeof(h->vibro));
        h->squeeze = 0.0f;
        h->q_ffb_set = h->q_vibro_mask = h->q_squeeze_set = 0;
    }
    log_call(CALL_STOP, right, 0, rc, NULL, 0);
    pthread_mutex_unlock(&lock);
    return rc;
}

/* ---------------------------------------------------------------- scripting and records for tests */
void stub_sg_reset(void) {
    pthread_mutex_lock(&lock);
    reset_hand(&hands[0]);
    reset_hand(&hands[1]);
    init_result = SG_INIT_SENSECOM_RUNNING;
    started_here = 0;
    record_count = 0;
    pthread_mutex_unlock(&lock);
}

void stub_sg_set_init_result(int32_t rc) {
    pthread_mutex_lock(&lock);
    init_result = rc;
    pthread_mutex_unlock(&lock);
}

void stub_sg_set_connected(int32_t right, int32_t connected) {
    pthread_mutex_lock(&lock);
    hand(right)->connected = connected != 0;
    pthread_mutex_unlock(&lock);
}

void stub_sg_set_supports_squeeze(int32_t right, int32_t supported) {
    pthread_mutex_lock(&lock);
    hand(right)->supports_squeeze = supported != 0;
    pthread_mutex_unlock(&lock);
}

void stub_sg_set_angles(int32_t right, const float angles[N_ANGLES]) {
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    memcpy(h->angles, angles, sizeof(h->angles));
    free(h->frames);
    h->frames = NULL;
    h->n_frames = 0;
    pthread_mutex_unlock(&lock);
}

int32_t stub_sg_play(int32_t right, const float *frames, int32_t n_frames, double rate_hz) {
    if (!frames || n_frames <= 0 || rate_hz <= 0.0) return SG_ERR_INVALID_ARG;
    float *copy = malloc(sizeof(float) * N_ANGLES * (size_t)n_frames);
    if (!copy) return SG_ERR_SDK;
    memcpy(copy, frames, sizeof(float) * N_ANGLES * (size_t)n_frames);
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    free(h->frames);
    h->frames = copy;
    h->n_frames = n_frames;
    h->rate_hz = rate_hz;
    h->play_start_ns = now_ns();
    pthread_mutex_unlock(&lock);
    return 1;
}

void stub_sg_set_imu(int32_t right, const float wxyz[4]) {
    pthread_mutex_lock(&lock);
    memcpy(hand(right)->imu, wxyz, sizeof(float) * 4);
    pthread_mutex_unlock(&lock);
}

uint64_t stub_sg_record_count(void) { return record_count; }

size_t stub_sg_record_size(void) { return sizeof(stub_sg_record); }

int32_t stub_sg_record_get(uint64_t index, stub_sg_record *out) {
    if (!out) return SG_ERR_INVALID_ARG;
    pthread_mutex_lock(&lock);
    int32_t ok = index < record_count && record_count - index <= LOG_LEN;
    if (ok) *out = records[index % LOG_LEN];
    pthread_mutex_unlock(&lock);
    return ok ? 1 : 0;
}

void stub_sg_glove_state(int32_t right, float ffb[5], float vibro[N_LOCATIONS], float *squeeze) {
    pthread_mutex_lock(&lock);
    hand_t *h = hand(right);
    memcpy(ffb, h->ffb, sizeof(h->ffb));
    memcpy(vibro, h->vibro, sizeof(h->vibro));
    *squeeze = h->squeeze;
    pthread_mutex_unlock(&lock);
}

uint64_t stub_sg_angle_reads(int32_t right) { return hand(right)->angle_reads; }

__attribute__((constructor)) static void stub_sg_load(void) { stub_sg_reset(); }
