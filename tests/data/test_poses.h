// A person for the rig tests: the SBU 15 joints of someone standing, arms slightly forward,
// facing +Z, in metres; rigid (every bone keeps its length however it is turned).
#ifndef MIXMATCH_TESTS_DATA_TEST_POSES_H_
#define MIXMATCH_TESTS_DATA_TEST_POSES_H_

#include <cmath>

#include "Eigen/Geometry"
#include "model/data/motion.h"

namespace mixmatch::testing {

// Joint j of frame t at kStanding[j], turned about +Y by `turns` whole turns spread over the
// frames (0: standing still) and moved by `at`.
inline Frames StandingSbu15(int T, double turns = 0,
                            Eigen::Vector3f at = Eigen::Vector3f(0.5f, 0, 2)) {
  static const float kStanding[15][3] = {
      {0, 1.65f, 0},      {0, 1.45f, 0},        {0, 1.2f, 0},        {0.18f, 1.45f, 0},
      {0.3f, 1.2f, 0.1f}, {0.35f, 0.95f, 0.2f}, {-0.18f, 1.45f, 0},  {-0.3f, 1.2f, 0},
      {-0.3f, 0.95f, 0},  {0.1f, 0.95f, 0},     {0.1f, 0.5f, 0.05f}, {0.1f, 0.08f, 0},
      {-0.1f, 0.95f, 0},  {-0.1f, 0.5f, 0},     {-0.1f, 0.08f, 0}};
  Frames f(T, 45);
  for (int t = 0; t < T; ++t) {
    const float a = static_cast<float>(2 * M_PI * turns * t / std::max(1, T - 1));
    const Eigen::Matrix3f R = Eigen::AngleAxisf(a, Eigen::Vector3f::UnitY()).toRotationMatrix();
    for (int j = 0; j < 15; ++j) {
      const Eigen::Vector3f p =
          R * Eigen::Vector3f(kStanding[j][0], kStanding[j][1], kStanding[j][2]) + at;
      f.row(t).segment(3 * j, 3) = p.transpose();
    }
  }
  return f;
}

}  // namespace mixmatch::testing

#endif  // MIXMATCH_TESTS_DATA_TEST_POSES_H_
