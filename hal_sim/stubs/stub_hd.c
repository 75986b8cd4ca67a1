/*
 * Stub OpenHaptics HD library: exports the hd* symbols the Touch X driver binds (devices.md §3.4) so that
 * the real ctypes binding and the real device-host process can run without a Touch X.
 *
 * What it does, and what must hold:
 * - hdInitDevice returns handle 1 (or HD_INVALID_HANDLE plus an error when told to fail);
 * - hdScheduleAsynchronous stores the callback; hdStartScheduler starts a pthread that calls every scheduled
 *   callback once per tick at the scheduler rate (default 1000 Hz, absolute deadlines on CLOCK_MONOTONIC),
 *   i.e. the callback runs on a thread the caller did not create, as with the real library;
 * - inside a frame (hdBeginFrame .. hdEndFrame) hdGet* serve the scripted pose, velocity, buttons and device
 *   constants; hdSetDoublev(HD_CURRENT_FORCE) stores the force and hdEndFrame logs it with tick and time;
 * - hdGetError pops errors, most recent first; errors come from misuse (frame nesting, unknown enum, force
 *   above HD_NOMINAL_MAX_FORCE) or are injected by a test.
 *
 * A test scripts the device and reads the records through a control block: a file named by the environment
 * variable TELEIMPEDANCE_HD_STUB_CONTROL, mapped MAP_SHARED, so a test process can drive a stub loaded in
 * another process (the driver's device host). Without the variable the stub uses a private block with
 * defaults. The Python mirror of the block is teleimpedance.hal_sim.stubs.hd_control.HdStubControl; keep the
 * two in the same order (hd_stub_control_size() lets Python check).
 */
#define _GNU_SOURCE
#include <errno.h>
#include <fcntl.h>
#include <math.h>
#include <pthread.h>
#include <stddef.h>
#include <stdint.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/mman.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>

typedef unsigned int HDuint, HDenum, HDerror, HHD, HDCallbackCode;
typedef int HDint;
typedef unsigned char HDboolean;
typedef double HDdouble;
typedef float HDfloat;
typedef long HDlong;
typedef unsigned long HDulong, HDSchedulerHandle;
typedef unsigned short HDushort;
typedef const char *HDstring;
typedef HDCallbackCode (*HDSchedulerCallback)(void *);

typedef struct {
    HDerror errorCode;
    int internalErrorCode;
    HHD hHD;
} HDErrorInfo;

/* hdDefines.h values (devices.md §3.5) */
#define HD_INVALID_HANDLE 0xFFFFFFFFu
#define HD_CALLBACK_DONE 0u
#define HD_CALLBACK_CONTINUE 1u
#define HD_SUCCESS 0x0000
#define HD_INVALID_ENUM 0x0100
#define HD_INVALID_VALUE 0x0101
#define HD_INVALID_OPERATION 0x0102
#define HD_BAD_HANDLE 0x0104
#define HD_EXCEEDED_MAX_FORCE 0x0201
#define HD_DEVICE_ALREADY_INITIATED 0x0301
#define HD_ILLEGAL_BEGIN 0x0400
#define HD_ILLEGAL_END 0x0401
#define HD_SCHEDULER_FULL 0x0501

#define HD_CURRENT_BUTTONS 0x2000
#define HD_CURRENT_SAFETY_SWITCH 0x2001
#define HD_CURRENT_INKWELL_SWITCH 0x2002
#define HD_CURRENT_POSITION 0x2050
#define HD_CURRENT_VELOCITY 0x2051
#define HD_CURRENT_TRANSFORM 0x2052
#define HD_DEVICE_MODEL_TYPE 0x2501
#define HD_DEVICE_DRIVER_VERSION 0x2502
#define HD_DEVICE_VENDOR 0x2503
#define HD_DEVICE_SERIAL_NUMBER 0x2504
#define HD_DEVICE_FIRMWARE_VERSION 0x2505
#define HD_INPUT_DOF 0x2553
#define HD_OUTPUT_DOF 0x2554
#define HD_UPDATE_RATE 0x2600
#define HD_INSTANTANEOUS_UPDATE_RATE 0x2601
#define HD_NOMINAL_MAX_FORCE 0x2603
#define HD_NOMINAL_MAX_CONTINUOUS_FORCE 0x2604
#define HD_CURRENT_FORCE 0x2700
#define HD_FORCE_OUTPUT 0x4000
#define HD_CALIBRATION_OK 0x5000

#define STUB_MAGIC 0x48445354u /* "TSDH" little-endian */
#define FORCE_LOG_LEN 8192
#define MAX_CALLBACKS 16
#define ERROR_STACK 32

typedef struct {
    uint64_t tick;
    int64_t stamp_ns;
    double force[3];
} force_record;

typedef struct {
    uint32_t magic;
    uint32_t size;
    /* scripted device (written by the test) */
    double position_mm[3];
    double velocity_mm_s[3];
    double transform[16];
    double nominal_max_force;
    int32_t buttons;
    int32_t update_rate_hz;
    uint32_t fail_init;       /* nonzero: hdInitDevice fails with this HD error code */
    uint32_t stall;           /* nonzero: the scheduler thread stops calling callbacks */
    uint32_t inject_seq;      /* bump after setting inject_code / inject_internal */
    uint32_t inject_code;
    int32_t inject_internal;
    uint32_t inject_handled;  /* the stub copies inject_seq here once the error is queued */
    /* records (written by the stub) */
    uint64_t ticks;
    uint64_t frames;
    uint64_t frame_errors;
    uint64_t exceeded_max_force;
    uint64_t callback_on_foreign_thread;
    int32_t initialized;
    int32_t scheduler_running;
    int32_t force_output_enabled;
    int32_t calls_outside_frame;
    uint64_t force_count;
    force_record force_log[FORCE_LOG_LEN];
} hd_stub_control;

static hd_stub_control private_block;
static hd_stub_control *ctl = NULL;

static pthread_mutex_t lock = PTHREAD_MUTEX_INITIALIZER;
static pthread_cond_t sync_done = PTHREAD_COND_INITIALIZER;
static pthread_t sched_thread;
static pthread_t init_thread;
static volatile int sched_stop = 0;

static struct {
    HDSchedulerCallback cb;
    void *data;
    HDushort priority;
    int active;
} callbacks[MAX_CALLBACKS];

static struct {
    HDSchedulerCallback cb;
    void *data;
    int pending;
} sync_call;

static HDErrorInfo error_stack[ERROR_STACK];
static int error_top = 0;

static int in_frame = 0;
static double pending_force[3];
static int force_set_in_frame = 0;
static double frame_position[3], frame_velocity[3], frame_transform[16];
static int32_t frame_buttons;
static int64_t tick_start_ns;
static unsigned long scheduler_rate = 0;

static int64_t now_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000LL + ts.tv_nsec;
}

static void defaults(hd_stub_control *c) {
    memset(c, 0, sizeof(*c));
    c->magic = STUB_MAGIC;
    c->size = (uint32_t)sizeof(*c);
    for (int i = 0; i < 16; i++) c->transform[i] = (i % 5 == 0) ? 1.0 : 0.0;
    c->nominal_max_force = 7.9; /* a stub default, not a device fact: tests set their own value */
    c->update_rate_hz = 1000;
}

static hd_stub_control *block(void) {
    if (ctl) return ctl;
    const char *path = getenv("TELEIMPEDANCE_HD_STUB_CONTROL");
    if (path && *path) {
        int fd = open(path, O_RDWR);
        if (fd >= 0) {
            struct stat st;
            if (fstat(fd, &st) == 0 && (size_t)st.st_size >= sizeof(hd_stub_control)) {
                void *p = mmap(NULL, sizeof(hd_stub_control), PROT_READ | PROT_WRITE, MAP_SHARED, fd, 0);
                if (p != MAP_FAILED) ctl = (hd_stub_control *)p;
            }
            close(fd);
        }
        if (!ctl) fprintf(stderr, "stub_hd: cannot map control block %s; using defaults\n", path);
        else if (ctl->magic != STUB_MAGIC || ctl->size != sizeof(hd_stub_control)) {
            fprintf(stderr, "stub_hd: control block %s has magic %08x size %u, expected %08x size %zu\n", path,
                    ctl->magic, ctl->size, STUB_MAGIC, sizeof(hd_stub_control));
            ctl = NULL;
        }
    }
    if (!ctl) {
        defaults(&private_block);
        ctl = &private_block;
    }
    return ctl;
}

static void push_error_locked(HDerror code, int internal) {
    if (error_top == ERROR_STACK) { /* drop the oldest, keep the newest */
        memmove(error_stack, error_stack + 1, sizeof(HDErrorInfo) * (ERROR_STACK - 1));
        error_top--;
    }
    error_stack[error_top].errorCode = code;
    error_stack[error_top].internalErrorCode = internal;
    error_stack[error_top].hHD = 1;
    error_top++;
}

static void push_error(HDerror code, int internal) {
    pthread_mutex_lock(&lock);
    push_error_locked(code, internal);
    pthread_mutex_unlock(&lock);
}

/* ---------------------------------------------------------------- introspection for tests */
size_t hd_stub_control_size(void) { return sizeof(hd_stub_control); }
size_t hd_stub_force_log_offset(void) { return offsetof(hd_stub_control, force_log); }

/* ---------------------------------------------------------------- device */
HHD hdInitDevice(HDstring name) {
    (void)name;
    hd_stub_control *c = block();
    if (c->fail_init) {
        push_error(c->fail_init, -1);
        return HD_INVALID_HANDLE;
    }
    if (c->initialized) {
        push_error(HD_DEVICE_ALREADY_INITIATED, 0);
        return HD_INVALID_HANDLE;
    }
    c->initialized = 1;
    init_thread = pthread_self();
    return 1;
}

void hdMakeCurrentDevice(HHD h) {
    if (h != 1) push_error(HD_BAD_HANDLE, 0);
}

HHD hdGetCurrentDevice(void) { return block()->initialized ? 1 : HD_INVALID_HANDLE; }

void hdDisableDevice(HHD h) {
    if (h != 1) {
        push_error(HD_BAD_HANDLE, 0);
        return;
    }
    block()->initialized = 0;
}

static void latch_frame_state(hd_stub_control *c) {
    memcpy(frame_position, c->position_mm, sizeof(frame_position));
    memcpy(frame_velocity, c->velocity_mm_s, sizeof(frame_velocity));
    memcpy(frame_transform, c->transform, sizeof(frame_transform));
    frame_buttons = c->buttons;
}

void hdBeginFrame(HHD h) {
    hd_stub_control *c = block();
    if (h != 1 || !c->initialized) {
        push_error(HD_BAD_HANDLE, 0);
        return;
    }
    if (in_frame) {
        c->frame_errors++;
        push_error(HD_ILLEGAL_BEGIN, 0);
        return;
    }
    in_frame = 1;
    force_set_in_frame = 0;
    latch_frame_state(c);
}

void hdEndFrame(HHD h) {
    hd_stub_control *c = block();
    if (h != 1 || !in_frame) {
        c->frame_errors++;
        push_error(HD_ILLEGAL_END, 0);
        return;
    }
    in_frame = 0;
    c->frames++;
    if (force_set_in_frame) {
        double n = sqrt(pending_force[0] * pending_force[0] + pending_force[1] * pending_force[1] +
                        pending_force[2] * pending_force[2]);
        if (n > c->nominal_max_force * (1.0 + 1e-9)) {
            c->exceeded_max_force++;
            push_error(HD_EXCEEDED_MAX_FORCE, 0);
        }
        force_record *r = &c->force_log[c->force_count % FORCE_LOG_LEN];
        r->tick = c->ticks;
        r->stamp_ns = now_ns();
        memcpy(r->force, pending_force, sizeof(pending_force));
        __atomic_store_n(&c->force_count, c->force_count + 1, __ATOMIC_RELEASE);
    }
}

/* ---------------------------------------------------------------- errors */
HDErrorInfo hdGetError(void) {
    HDErrorInfo e = {HD_SUCCESS, 0, 0};
    pthread_mutex_lock(&lock);
    if (error_top > 0) e = error_stack[--error_top];
    pthread_mutex_unlock(&lock);
    return e;
}

HDstring hdGetErrorString(HDerror code) {
    switch (code) {
    case HD_SUCCESS: return "No error";
    case HD_INVALID_ENUM: return "Invalid enumeration value";
    case HD_INVALID_VALUE: return "Invalid value";
    case HD_INVALID_OPERATION: return "Invalid operation";
    case HD_BAD_HANDLE: return "Bad device handle";
    case HD_EXCEEDED_MAX_FORCE: return "Exceeded max force";
    case HD_DEVICE_ALREADY_INITIATED: return "Device already initiated";
    case HD_ILLEGAL_BEGIN: return "Illegal begin frame";
    case HD_ILLEGAL_END: return "Illegal end frame";
    default: return "Stub HD error";
    }
}

/* ---------------------------------------------------------------- enable / disable */
void hdEnable(HDenum cap) {
    if (cap == HD_FORCE_OUTPUT) block()->force_output_enabled = 1;
    else if (cap < 0x4000 || cap > 0x4004) push_error(HD_INVALID_ENUM, 0);
}

void hdDisable(HDenum cap) {
    if (cap == HD_FORCE_OUTPUT) block()->force_output_enabled = 0;
    else if (cap < 0x4000 || cap > 0x4004) push_error(HD_INVALID_ENUM, 0);
}

HDboolean hdIsEnabled(HDenum cap) { return cap == HD_FORCE_OUTPUT ? (HDboolean)block()->force_output_enabled : 0; }

/* ---------------------------------------------------------------- state */
static void note_outside_frame(HDenum p) {
    /* Current-state queries outside a frame are legal in OpenHaptics but give stale data; count them. */
    if (!in_frame && p >= 0x2000 && p < 0x2500) block()->calls_outside_frame++;
}

void hdGetDoublev(HDenum p, HDdouble *v) {
    hd_stub_control *c = block();
    note_outside_frame(p);
    const double *pos = in_frame ? frame_position : c->position_mm;
    const double *vel = in_frame ? frame_velocity : c->velocity_mm_s;
    const double *xf = in_frame ? frame_transform : c->transform;
    switch (p) {
    case HD_CURRENT_POSITION: memcpy(v, pos, 3 * sizeof(double)); break;
    case HD_CURRENT_VELOCITY: memcpy(v, vel, 3 * sizeof(double)); break;
    case HD_CURRENT_TRANSFORM: memcpy(v, xf, 16 * sizeof(double)); break;
    case HD_NOMINAL_MAX_FORCE: v[0] = c->nominal_max_force; break;
    case HD_NOMINAL_MAX_CONTINUOUS_FORCE: v[0] = c->nominal_max_force * 0.25; break;
    case HD_CURRENT_FORCE: memcpy(v, pending_force, 3 * sizeof(double)); break;
    default: push_error(HD_INVALID_ENUM, (int)p);
    }
}

void hdGetFloatv(HDenum p, HDfloat *v) {
    double tmp[16];
    int n = (p == HD_CURRENT_TRANSFORM) ? 16 : (p == HD_NOMINAL_MAX_FORCE || p == HD_NOMINAL_MAX_CONTINUOUS_FORCE) ? 1 : 3;
    hdGetDoublev(p, tmp);
    for (int i = 0; i < n; i++) v[i] = (float)tmp[i];
}

void hdGetIntegerv(HDenum p, HDint *v) {
    hd_stub_control *c = block();
    note_outside_frame(p);
    switch (p) {
    case HD_CURRENT_BUTTONS: v[0] = in_frame ? frame_buttons : c->buttons; break;
    case HD_CURRENT_SAFETY_SWITCH: v[0] = 1; break;
    case HD_CURRENT_INKWELL_SWITCH: v[0] = 0; break;
    case HD_UPDATE_RATE:
    case HD_INSTANTANEOUS_UPDATE_RATE: v[0] = scheduler_rate ? (int)scheduler_rate : c->update_rate_hz; break;
    case HD_INPUT_DOF: v[0] = 6; break;
    case HD_OUTPUT_DOF: v[0] = 3; break;
    default: push_error(HD_INVALID_ENUM, (int)p);
    }
}

void hdGetBooleanv(HDenum p, HDboolean *v) {
    HDint i = 0;
    hdGetIntegerv(p, &i);
    v[0] = (HDboolean)(i != 0);
}

void hdGetLongv(HDenum p, HDlong *v) {
    HDint i = 0;
    hdGetIntegerv(p, &i);
    v[0] = i;
}

HDstring hdGetString(HDenum p) {
    switch (p) {
    case HD_DEVICE_MODEL_TYPE: return "Stub Touch X";
    case HD_DEVICE_DRIVER_VERSION: return "stub-1";
    case HD_DEVICE_VENDOR: return "teleimpedance stub";
    case HD_DEVICE_SERIAL_NUMBER: return "STUB-0001";
    case HD_DEVICE_FIRMWARE_VERSION: return "0";
    default: push_error(HD_INVALID_ENUM, (int)p); return NULL;
    }
}

void hdSetDoublev(HDenum p, const HDdouble *v) {
    if (p != HD_CURRENT_FORCE) {
        push_error(HD_INVALID_ENUM, (int)p);
        return;
    }
    if (!in_frame) {
        block()->frame_errors++;
        push_error(HD_INVALID_OPERATION, (int)p);
        return;
    }
    memcpy(pending_force, v, sizeof(pending_force));
    force_set_in_frame = 1;
}

void hdSetFloatv(HDenum p, const HDfloat *v) {
    double d[3] = {v[0], v[1], v[2]};
    hdSetDoublev(p, d);
}

void hdSetIntegerv(HDenum p, const HDint *v) {
    (void)v;
    push_error(HD_INVALID_ENUM, (int)p);
}

HDenum hdCheckCalibration(void) { return HD_CALIBRATION_OK; }
void hdUpdateCalibration(HDenum style) { (void)style; }

/* ---------------------------------------------------------------- scheduler */
void hdSetSchedulerRate(HDulong hz) {
    if (hz == 0 || hz > 10000) {
        push_error(HD_INVALID_VALUE, (int)hz);
        return;
    }
    scheduler_rate = hz;
}

HDdouble hdGetSchedulerTimeStamp(void) { return (double)(now_ns() - tick_start_ns) * 1e-9; }

HDSchedulerHandle hdScheduleAsynchronous(HDSchedulerCallback cb, void *data, HDushort priority) {
    pthread_mutex_lock(&lock);
    for (int i = 0; i < MAX_CALLBACKS; i++) {
        if (!callbacks[i].active) {
            callbacks[i].cb = cb;
            callbacks[i].data = data;
            callbacks[i].priority = priority;
            callbacks[i].active = 1;
            pthread_mutex_unlock(&lock);
            return (HDSchedulerHandle)(i + 1);
        }
    }
    push_error_locked(HD_SCHEDULER_FULL, 0);
    pthread_mutex_unlock(&lock);
    return 0;
}

void hdUnschedule(HDSchedulerHandle h) {
    pthread_mutex_lock(&lock);
    if (h >= 1 && h <= MAX_CALLBACKS) callbacks[h - 1].active = 0;
    else push_error_locked(HD_INVALID_VALUE, (int)h);
    pthread_mutex_unlock(&lock);
}

HDboolean hdWaitForCompletion(HDSchedulerHandle h, HDuint wait_code) {
    for (;;) {
        pthread_mutex_lock(&lock);
        int active = (h >= 1 && h <= MAX_CALLBACKS) ? callbacks[h - 1].active : 0;
        pthread_mutex_unlock(&lock);
        if (!active || wait_code == 0) return (HDboolean)active;
        usleep(1000);
    }
}

static void *scheduler_main(void *arg) {
    (void)arg;
    hd_stub_control *c = block();
    struct timespec next;
    clock_gettime(CLOCK_MONOTONIC, &next);
    while (!sched_stop) {
        unsigned long hz = scheduler_rate ? scheduler_rate : (unsigned long)(c->update_rate_hz > 0 ? c->update_rate_hz : 1000);
        long period = 1000000000L / (long)hz;
        next.tv_nsec += period;
        while (next.tv_nsec >= 1000000000L) {
            next.tv_nsec -= 1000000000L;
            next.tv_sec++;
        }
        while (clock_nanosleep(CLOCK_MONOTONIC, TIMER_ABSTIME, &next, NULL) == EINTR) {
        }
        if (c->stall) continue;
        tick_start_ns = now_ns();
        if (c->inject_seq != c->inject_handled) {
            push_error(c->inject_code, c->inject_internal);
            c->inject_handled = c->inject_seq;
        }
        if (!pthread_equal(pthread_self(), init_thread)) c->callback_on_foreign_thread = 1;
        /* Highest priority first, as the real scheduler orders callbacks by priority. */
        int order[MAX_CALLBACKS], n = 0;
        pthread_mutex_lock(&lock);
        for (int i = 0; i < MAX_CALLBACKS; i++)
            if (callbacks[i].active) order[n++] = i;
        pthread_mutex_unlock(&lock);
        for (int a = 1; a < n; a++)
            for (int b = a; b > 0 && callbacks[order[b]].priority > callbacks[order[b - 1]].priority; b--) {
                int t = order[b];
                order[b] = order[b - 1];
                order[b - 1] = t;
            }
        for (int k = 0; k < n; k++) {
            int i = order[k];
            HDCallbackCode rc = callbacks[i].cb(callbacks[i].data);
            if (rc == HD_CALLBACK_DONE) {
                pthread_mutex_lock(&lock);
                callbacks[i].active = 0;
                pthread_mutex_unlock(&lock);
            }
        }
        pthread_mutex_lock(&lock);
        if (sync_call.pending) {
            HDSchedulerCallback cb = sync_call.cb;
            void *data = sync_call.data;
            pthread_mutex_unlock(&lock);
            while (cb(data) != HD_CALLBACK_DONE) {
            }
            pthread_mutex_lock(&lock);
            sync_call.pending = 0;
            pthread_cond_broadcast(&sync_done);
        }
        pthread_mutex_unlock(&lock);
        __atomic_store_n(&c->ticks, c->ticks + 1, __ATOMIC_RELEASE);
    }
    return NULL;
}

void hdScheduleSynchronous(HDSchedulerCallback cb, void *data, HDushort priority) {
    (void)priority;
    hd_stub_control *c = block();
    if (!c->scheduler_running) {
        while (cb(data) != HD_CALLBACK_DONE) {
        }
        return;
    }
    pthread_mutex_lock(&lock);
    while (sync_call.pending) pthread_cond_wait(&sync_done, &lock);
    sync_call.cb = cb;
    sync_call.data = data;
    sync_call.pending = 1;
    while (sync_call.pending) pthread_cond_wait(&sync_done, &lock);
    pthread_mutex_unlock(&lock);
}

void hdStartScheduler(void) {
    hd_stub_control *c = block();
    if (c->scheduler_running) return;
    sched_stop = 0;
    if (pthread_create(&sched_thread, NULL, scheduler_main, NULL) != 0) {
        push_error(0x0304 /* HD_TIMER_ERROR */, errno);
        return;
    }
    c->scheduler_running = 1;
}

void hdStopScheduler(void) {
    hd_stub_control *c = block();
    if (!c->scheduler_running) return;
    sched_stop = 1;
    pthread_join(sched_thread, NULL);
    c->scheduler_running = 0;
}
