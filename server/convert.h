// convert.h: conversion between the public protobuf API (blendseg.v1) and the
// plain lib structs. Besides the service, this is the only server file that
// touches generated types.
//
// Enum values map by number: blendseg::Stage, PatchClass and RepairKind were
// numbered to match blendseg.v1.Stage, PatchClass and RepairKind.
#ifndef BLENDSEG_SERVER_CONVERT_H_
#define BLENDSEG_SERVER_CONVERT_H_

#include <cstddef>
#include <cstdint>
#include <string>
#include <vector>

#include <grpcpp/support/status.h>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "blendseg/v1/blendseg.pb.h"
#include "common/stage.h"
#include "editing/edit_blends.h"
#include "editing/edit_validation.h"
#include "mesh/mesh.h"
#include "mesh/repair.h"
#include "pipeline/segment.h"

namespace blendseg::server {

// Default budget of one SegmentResultPart's serialized size, 4 MiB.
inline constexpr size_t kDefaultMaxPartBytes = size_t{4} << 20;

// CheckMeshRequest makes the O(1) checks of a request mesh that need no
// decoding, so that the service can refuse a bad request before queueing it:
// the mesh is present and has an encoding; for a RawMesh, the positions and
// indices lengths are multiples of 3, there is at least one face and no more
// than limits.max_faces; for Draco, the byte string is not empty.
// Returns INVALID_ARGUMENT naming the problem, e.g. "faces that are not
// triangles: indices length 10 is not a multiple of 3".
absl::Status CheckMeshRequest(const v1::Mesh& mesh, const MeshLimits& limits);

// MeshFromProto decodes a request mesh into a Mesh (#V positions, #F faces in
// the request's face order; for Draco the decoded order).
//  - Draco bytes are decoded with blendseg::DecodeDraco (its errors, e.g.
//    "not a Draco file" or "a point cloud, not a mesh", pass through), then
//    checked with blendseg::ValidateMesh (no faces, more than
//    limits.max_faces, out-of-range corner, non-finite coordinate).
//  - A RawMesh gets the CheckMeshRequest checks first (so that an oversized
//    mesh is refused before anything is allocated), then every index must be
//    < #V and every coordinate finite.
// Errors: INVALID_ARGUMENT with a message naming the first problem.
absl::StatusOr<Mesh> MeshFromProto(const v1::Mesh& mesh, const MeshLimits& limits);

// OptionsFromProto converts request options: every unset optional field takes
// the lib default (SegmentOptions{}), then the whole struct is checked with
// blendseg::ValidateSegmentOptions. Repair options are not part of the API
// and keep their defaults.
// Errors: INVALID_ARGUMENT naming the first out-of-range option.
absl::StatusOr<SegmentOptions> OptionsFromProto(const v1::SegmentOptions& options);

// OptionsToProto converts lib options to the API message with every field
// set (GetServerInfo reports SegmentOptions{} this way).
v1::SegmentOptions OptionsToProto(const SegmentOptions& options);

// ResultContent says which parts of a result a request asked for.
struct ResultContent {
  bool face_patch = true;
  bool patches = true;
  bool face_initial_class = false;
  bool face_curvature = false;
};

// ContentFromProto applies the defaults of blendseg.v1.ResultContent (unset
// face_patch/patches = true, unset per-face extras = false).
ResultContent ContentFromProto(const v1::ResultContent& content);

// OutputsFor gives the per-face arrays the pipeline must compute for
// `content`.
SegmentOutputs OutputsFor(const ResultContent& content);

// ResultToProto converts a pipeline result into the SegmentResultPart
// messages of a Segment stream, in order:
//  - the first part carries the summary: face_count = result.face_patch
//    size, vertex_count = statistics.input_vertices, repairs, timings (in
//    result order), statistics and patch_count = the number of patches the
//    segmentation found (also when `content` leaves the patch list out);
//  - then the patch list (when content.patches) and the requested per-face
//    arrays fill parts in order, each part continuing where the previous
//    one ended; every part's per-face arrays cover the same faces, starting
//    at its face_offset.
// Every part's serialized size stays within `max_part_bytes`, except a part
// holding a single patch that alone is larger (it travels alone).
// Preconditions: the per-face arrays that `content` asks for have
// result.face_patch.size() entries (the pipeline's contract); violations
// return INTERNAL. max_part_bytes must be at least 1024 (INVALID_ARGUMENT).
absl::StatusOr<std::vector<v1::SegmentResultPart>> ResultToProto(
    const SegmentResult& result, const ResultContent& content,
    size_t max_part_bytes = kDefaultMaxPartBytes);

// EditSpecFromProto converts the operation and patch ids of an edit request
// and checks them with blendseg::ValidateEditSpec (editing/edit_validation.h:
// radii and scales finite and > 0, profiles, sharp_angle, at most
// kMaxEditPatchIds ids without repeats; O(n log n)), so that a bad request
// is refused before it is queued. Checked here only: an operation is set
// ("request has no operation: set one of ...") and every patch id fits an
// int32 (ids are ignored by add_blends).
// Errors: INVALID_ARGUMENT naming the field and the value, e.g.
// "set_radius.radius must be > 0, got -1".
absl::StatusOr<EditSpec> EditSpecFromProto(const v1::EditRequest& request);

// EditOptionsFromProto applies the defaults of blendseg.v1.EditOptions
// (unset = EditOptions{}) and checks the result with
// blendseg::ValidateEditOptions (the EditOptionRanges() table;
// INVALID_ARGUMENT naming the field).
absl::StatusOr<EditOptions> EditOptionsFromProto(const v1::EditOptions& options);

// EditResultToProto converts an edit result into the EditResultPart
// messages of an Edit stream, in order: the first part carries the summary
// (edit's blends and statistics, `timings` = the whole job's stages in run
// order, face and vertex count of edit.mesh) and draco_size; `draco` (the
// encoded edit.mesh) follows in chunks, the first in the first part, each
// chunk's draco_offset where the previous one ended; then one part per
// SegmentResultPart that ResultToProto makes of `segmentation` (the
// edited mesh's). Every part's serialized size stays within
// `max_part_bytes`, except a summary or a single patch that alone is
// larger. Errors: those of ResultToProto; INTERNAL when `segmentation` does
// not have one face per face of edit.mesh or `draco` is empty;
// INVALID_ARGUMENT for max_part_bytes < 1030 (ResultToProto's 1024 plus the
// segmentation field's envelope).
absl::StatusOr<std::vector<v1::EditResultPart>> EditResultToProto(
    const EditResult& edit, const std::vector<StageTiming>& timings, const std::string& draco,
    const SegmentResult& segmentation, const ResultContent& content,
    size_t max_part_bytes = kDefaultMaxPartBytes);

// StageToProto maps a stage by number.
v1::Stage StageToProto(Stage stage);

// PatchToProto converts one patch with its fitted parameters.
v1::Patch PatchToProto(const Patch& patch);

// ToGrpcStatus maps an absl::Status to the grpc::Status with the same code
// (the numbering is identical) and message.
grpc::Status ToGrpcStatus(const absl::Status& status);

}  // namespace blendseg::server

#endif  // BLENDSEG_SERVER_CONVERT_H_
