/*
 * sg_shim.cpp: the C ABI of sg_shim.h implemented on SGCore's HandLayer (the static interface the SenseGlove
 * docs recommend for Nova 2, "SGCore Nova 2.0 Functions") and SGConnect.
 *
 * Build on a rig with the SenseGlove-API checkout: see build.sh (clang++ with libc++, because libsgcore.so is
 * built against libc++). This file cannot be compiled without those headers; the project's tests use the C stub
 * hal_sim/stubs/stub_sg_shim.c, which exports the same functions.
 *
 * Every entry point catches all C++ exceptions: an exception must never unwind into ctypes.
 */
#include "sg_shim.h"

#include <exception>
#include <memory>
#include <vector>

#include <SenseGlove/Connect/SGConnect.hpp>
#include <SenseGlove/Core/Anatomy.hpp>
#include <SenseGlove/Core/HandLayer.hpp>
#include <SenseGlove/Core/HandPose.hpp>
#include <SenseGlove/Core/HapticGlove.hpp>
#include <SenseGlove/Core/Quat.hpp>
#include <SenseGlove/Core/SenseCom.hpp>
#include <SenseGlove/Core/Vect3D.hpp>

using SGCore::EHapticLocation;
using SGCore::HandLayer;
using SGCore::HandPose;
using SGCore::HapticGlove;
using SGCore::Kinematics::Anatomy;
using SGCore::Kinematics::Quat;
using SGCore::Kinematics::Vect3D;

namespace {

bool g_started_connect = false;

int32_t copy_angles(const std::vector<std::vector<Vect3D>> &angles, float out[5][3][3]) {
    if (angles.size() < 5) return SG_ERR_SDK;
    for (int f = 0; f < 5; ++f) {
        if (angles[f].size() < 3) return SG_ERR_SDK;
        for (int j = 0; j < 3; ++j) {
            out[f][j][0] = angles[f][j].GetX();
            out[f][j][1] = angles[f][j].GetY();
            out[f][j][2] = angles[f][j].GetZ();
        }
    }
    return 1;
}

template <typename F>
int32_t guarded(F &&body) {
    try {
        return body();
    } catch (...) {
        return SG_ERR_SDK;
    }
}

bool valid_location(int32_t loc) {
    return loc >= static_cast<int32_t>(EHapticLocation::ThumbTip) &&
           loc <= static_cast<int32_t>(EHapticLocation::WholeHand);
}

}  // namespace

extern "C" {

int32_t sg_abi_version(void) { return SG_SHIM_ABI_VERSION; }

int32_t sg_init(int32_t start_connect) {
    return guarded([&]() -> int32_t {
        if (SGCore::SenseCom::ScanningActive()) return SG_INIT_SENSECOM_RUNNING;
        if (!start_connect) return SG_INIT_NOT_RUNNING;
        // Only one process may own SGConnect (devices.md §4.7): we checked ScanningActive() first.
        int32_t rc = SGConnect::Init();
        if (rc > 0) {
            g_started_connect = true;
            return SG_INIT_STARTED_HERE;
        }
        if (rc == 0) return SG_INIT_STARTED_HERE;  // already running inside this program
        return -100 + rc;
    });
}

int32_t sg_dispose(void) {
    return guarded([&]() -> int32_t {
        if (!g_started_connect) return 0;
        g_started_connect = false;
        return SGConnect::Dispose();
    });
}

int32_t sg_connected(int32_t right) {
    return guarded([&]() -> int32_t { return HandLayer::DeviceConnected(right != 0) ? 1 : 0; });
}

int32_t sg_get_hand_angles(int32_t right, float out[5][3][3]) {
    if (!out) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        HandPose pose;
        if (!HandLayer::GetHandPose(right != 0, pose)) return 0;  // no pose yet (calibrating, corrupt packet)
        return copy_angles(pose.GetHandAngles(), out);
    });
}

int32_t sg_get_reference_angles(int32_t right, int32_t which, float out[5][3][3]) {
    if (!out || (which != SG_POSE_FLAT && which != SG_POSE_FIST)) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        const bool r = right != 0;
        return copy_angles(which == SG_POSE_FLAT ? Anatomy::GetFlatHandAngles(r) : Anatomy::GetFistHandAngles(r), out);
    });
}

int32_t sg_get_imu(int32_t right, float out_wxyz[4]) {
    if (!out_wxyz) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        std::shared_ptr<HapticGlove> glove;
        if (!HandLayer::GetGloveInstance(right != 0, glove) || !glove) return SG_ERR_NOT_CONNECTED;
        Quat q;
        if (!glove->GetImuRotation(q)) return 0;
        out_wxyz[0] = q.GetW();
        out_wxyz[1] = q.GetX();
        out_wxyz[2] = q.GetY();
        out_wxyz[3] = q.GetZ();
        return 1;
    });
}

int32_t sg_get_battery(int32_t right, float *out_level) {
    if (!out_level) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        std::shared_ptr<HapticGlove> glove;
        if (!HandLayer::GetGloveInstance(right != 0, glove) || !glove) return SG_ERR_NOT_CONNECTED;
        float level = -1.0f;
        if (!glove->GetBatteryLevel(level)) return 0;
        *out_level = level;
        return 1;
    });
}

int32_t sg_supports_squeeze(int32_t right) {
    return guarded([&]() -> int32_t { return HandLayer::SupportsWristSqueeze(right != 0) ? 1 : 0; });
}

int32_t sg_set_ffb(int32_t right, const float levels[5]) {
    if (!levels) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        std::vector<float> v(levels, levels + 5);
        return HandLayer::QueueCommand_ForceFeedbackLevels(right != 0, v, false) ? 1 : SG_ERR_SDK;
    });
}

int32_t sg_set_vibro(int32_t right, int32_t location, float amplitude) {
    if (!valid_location(location)) return SG_ERR_INVALID_ARG;
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        const auto loc = static_cast<EHapticLocation>(location);
        return HandLayer::QueueCommand_VibroLevel(right != 0, loc, amplitude, false) ? 1 : SG_ERR_SDK;
    });
}

int32_t sg_set_squeeze(int32_t right, float level) {
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        if (!HandLayer::SupportsWristSqueeze(right != 0)) return SG_ERR_UNSUPPORTED;
        return HandLayer::QueueCommand_WristSqueeze(right != 0, level, false) ? 1 : SG_ERR_SDK;
    });
}

int32_t sg_send(int32_t right) {
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        return HandLayer::SendHaptics(right != 0) ? 1 : SG_ERR_SDK;
    });
}

int32_t sg_stop_haptics(int32_t right) {
    return guarded([&]() -> int32_t {
        if (!HandLayer::DeviceConnected(right != 0)) return SG_ERR_NOT_CONNECTED;
        HandLayer::StopAllHaptics(right != 0);
        return 1;
    });
}

}  // extern "C"
