// Motion frames on the command line's side of the client library: conversion between the
// model layer's Frames (Eigen) and the library's PoseFrames, resampling, and mapping a file's
// joints onto the model's. Part of the CLI layer (mixmatch_cli), not of mixmatch_client.
#ifndef MIXMATCH_CLIENT_FRAMES_H_
#define MIXMATCH_CLIENT_FRAMES_H_

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "client/client.h"
#include "model/data/joint_map.h"
#include "model/data/motion.h"

namespace mixmatch::client {

PoseFrames ToPoseFrames(const Frames& frames);
Frames ToFrames(const PoseFrames& frames);

// Linear resampling of (T, C) frames from `from_fps` to `to_fps`: frame k of the result is at
// time k / to_fps, for every such time within the input's span [0, (T - 1) / from_fps].
// REQUIRES: from_fps > 0, to_fps > 0, frames.rows() >= 1.
Frames ResampleFrames(const Frames& frames, double from_fps, double to_fps);

// The columns of `frames` (J' joints named `file_joints`, may be empty) in the order of
// `model_joints` (J), through the joint map `map` or, when null, the one MapJoints finds
// (model/data/joint_map.h: the model's own names, a built-in rig such as CMU BVH, Mixamo,
// Unity or SMPL, or an unnamed file of J joints). The client maps rigs before sending: the
// server sees the model's joints only. InvalidArgument naming `file`, the joints it cannot
// place and the known rigs otherwise.
absl::StatusOr<Frames> MatchJoints(const Frames& frames,
                                   const std::vector<std::string>& file_joints,
                                   const std::vector<std::string>& model_joints,
                                   const std::string& file, const JointMap* map = nullptr);

}  // namespace mixmatch::client

#endif  // MIXMATCH_CLIENT_FRAMES_H_
