// patch.h: a segmented patch with its surface class and fitted primitive.
#ifndef BLENDSEG_PATCHES_PATCH_H_
#define BLENDSEG_PATCHES_PATCH_H_

#include <cstdint>
#include <string_view>
#include <variant>
#include <vector>

#include <Eigen/Core>

namespace blendseg {

// PatchClass numbers match blendseg.v1.PatchClass.
enum class PatchClass : int {
  kPlane = 1,
  kCylinder = 2,
  kCone = 3,
  kSphere = 4,
  kTorus = 5,
  kBlend = 6,
  kFreeform = 7,
};

// PatchClassName is the result.json name: "plane", "cylinder", "cone",
// "sphere", "torus", "blend", "freeform".
std::string_view PatchClassName(PatchClass patch_class);

struct PlaneParams {
  Eigen::Vector3d point = Eigen::Vector3d::Zero();
  Eigen::Vector3d normal = Eigen::Vector3d::UnitZ();  // unit, outward
};
struct CylinderParams {
  Eigen::Vector3d axis_point = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();  // unit
  double radius = 0;
};
struct ConeParams {
  Eigen::Vector3d apex = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();  // unit, apex -> growing radius
  double half_angle = 0;                                // radians
};
struct SphereParams {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  double radius = 0;
};
struct TorusParams {
  Eigen::Vector3d center = Eigen::Vector3d::Zero();
  Eigen::Vector3d axis_dir = Eigen::Vector3d::UnitZ();  // unit
  double major_radius = 0;
  double minor_radius = 0;
};
struct RadiusSample {
  double t = 0;  // arclength fraction 0..1
  double radius = 0;
};
struct BSplineCurve {
  int degree = 3;
  std::vector<double> knots;
  std::vector<Eigen::Vector3d> control_points;
};
// BlendStart names how a rolling-ball fit was started (blendseg.v1.BlendFitStart).
enum class BlendStart : int {
  kAuto = 0,       // primitive where the blend fits a cylinder or torus, else offset
  kPrimitive = 1,  // the fitted cylinder's axis or torus's centre circle
  kOffset = 2,     // offset points p - r n
  kSkeleton = 3,   // the paper's mesh contraction
};
// A blend's trajectory piece: one sub-trajectory with its own radius.
struct BlendSection {
  double radius = 0;
  std::vector<RadiusSample> radius_profile;  // empty = constant
  std::vector<Eigen::Vector3d> trajectory;
  bool trajectory_closed = false;
  BSplineCurve bspline;
};
// How the rolling-ball fit of a blend went.
struct BlendConvergence {
  BlendStart start = BlendStart::kAuto;  // the start actually used
  int iterations = 0;                    // most over the sections
  double energy = 0;                     // eq. 10 energy per sample, summed over sections
  double rms_residual = 0;               // of sample distances minus the radius
  double max_residual = 0;
  bool converged = false;                // every section converged
};
struct BlendParams {
  double radius = 0;  // 0 = not fitted; mean radius when it varies
  std::vector<RadiusSample> radius_profile;      // empty = constant
  std::vector<Eigen::Vector3d> trajectory;       // dense ball-centre polyline
  bool trajectory_closed = false;
  BSplineCurve bspline;                          // empty control points = none
  std::vector<int32_t> supports;                 // patch ids
  // All sub-trajectories when the blend is several (the main one, which
  // the fields above repeat, first); empty when it is one.
  std::vector<BlendSection> sections;
  BlendConvergence convergence;                  // iterations 0 = not fitted
};
struct FreeformParams {};

using PrimitiveParams = std::variant<FreeformParams, PlaneParams, CylinderParams, ConeParams,
                                     SphereParams, TorusParams, BlendParams>;

struct Patch {
  int32_t id = 0;
  PatchClass patch_class = PatchClass::kFreeform;
  double area = 0;
  int64_t face_count = 0;
  double rms_error = 0;  // of patch vertices to the fitted surface
  double max_error = 0;
  PrimitiveParams params;
};

}  // namespace blendseg

#endif  // BLENDSEG_PATCHES_PATCH_H_
