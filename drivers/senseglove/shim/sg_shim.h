/*
 * sg_shim: a plain C ABI over SenseGlove's C++ SGCore library (HandLayer / Nova2Glove), for ctypes.
 *
 * libsgcore.so exports only C++-mangled symbols built against libc++ (devices.md §4.2), so Python cannot call
 * it directly; this shim is compiled on the rig (build.sh) against the SenseGlove-API headers and libraries.
 * The Python binding is teleimpedance.drivers.senseglove.binding; the test stub hal_sim/stubs/stub_sg_shim.c
 * exports the same functions. Keep the three in step and bump SG_SHIM_ABI_VERSION on any change.
 *
 * Conventions:
 * - `right` is 1 for the right-hand glove, 0 for the left;
 * - angles are SGCore's hand angles in radians, float[5][3][3] = finger (thumb..pinky) x joint (proximal..distal:
 *   CMC/MCP/IP for the thumb, MCP/PIP/DIP for the fingers) x axis (x pronation/supination, y flexion/extension,
 *   z abduction/adduction), exactly as HandPose::GetHandAngles() returns them;
 * - levels and amplitudes are 0..1; locations are SGCore::EHapticLocation values (0 Unknown, 1 ThumbTip,
 *   2 IndexTip, 3 MiddleTip, 4 RingTip, 5 PinkyTip, 6 PalmIndexSide, 7 PalmPinkySide, 8 WholeHand);
 * - set_* calls queue a command; sg_send flushes the queue to the glove as one message (SendHaptics);
 * - return codes: >= 0 success (1 = done / true, 0 = nothing to do / false), < 0 an SG_* error below.
 */
#ifndef SG_SHIM_H
#define SG_SHIM_H

#include <stdint.h>

#ifdef _WIN32
#define SG_SHIM_API __declspec(dllexport)
#else
#define SG_SHIM_API __attribute__((visibility("default")))
#endif

#define SG_SHIM_ABI_VERSION 1

/* sg_init results */
#define SG_INIT_SENSECOM_RUNNING 2   /* SenseCom (or another program) already runs the connection process */
#define SG_INIT_STARTED_HERE 1       /* this process started SGConnect (start_connect = 1) */
#define SG_INIT_NOT_RUNNING 0        /* no connection process and start_connect = 0 */

/* errors */
#define SG_ERR_NOT_CONNECTED (-1)    /* no glove for that hand */
#define SG_ERR_INVALID_ARG (-2)      /* NULL pointer, finger or location out of range */
#define SG_ERR_SDK (-3)              /* SGCore returned false or threw */
#define SG_ERR_UNSUPPORTED (-4)      /* the connected glove lacks the feature (e.g. no wrist squeeze) */
/* sg_init: SGConnect::Init's own negative codes are returned as -100 + code (-101 .. -103) */

/* reference poses for sg_get_reference_angles */
#define SG_POSE_FLAT 0
#define SG_POSE_FIST 1

#ifdef __cplusplus
extern "C" {
#endif

SG_SHIM_API int32_t sg_abi_version(void);
SG_SHIM_API int32_t sg_init(int32_t start_connect);
SG_SHIM_API int32_t sg_dispose(void);
SG_SHIM_API int32_t sg_connected(int32_t right);
SG_SHIM_API int32_t sg_get_hand_angles(int32_t right, float out[5][3][3]);
SG_SHIM_API int32_t sg_get_reference_angles(int32_t right, int32_t pose, float out[5][3][3]);
SG_SHIM_API int32_t sg_get_imu(int32_t right, float out_wxyz[4]);
SG_SHIM_API int32_t sg_get_battery(int32_t right, float *out_level);
SG_SHIM_API int32_t sg_supports_squeeze(int32_t right);
SG_SHIM_API int32_t sg_set_ffb(int32_t right, const float levels[5]);
SG_SHIM_API int32_t sg_set_vibro(int32_t right, int32_t location, float amplitude);
SG_SHIM_API int32_t sg_set_squeeze(int32_t right, float level);
SG_SHIM_API int32_t sg_send(int32_t right);
SG_SHIM_API int32_t sg_stop_haptics(int32_t right);

#ifdef __cplusplus
}
#endif

#endif /* SG_SHIM_H */
