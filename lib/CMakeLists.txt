# The geometry library: no gRPC here. One target per stage; blendseg_lib
# aggregates them. Include paths are relative to lib/ ("mesh/mesh.h").

add_library(blendseg_common STATIC
  common/cancel.cc
  common/memory_account.cc
  common/parallel.cc
  common/stage.cc)
target_include_directories(blendseg_common PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(blendseg_common PUBLIC absl::status absl::statusor absl::strings
                      PRIVATE TBB::tbb)

add_library(blendseg_mesh STATIC
  mesh/mesh.cc
  mesh/face_graph.cc
  mesh/part_scale.cc
  mesh/noise.cc
  mesh/mesh_io.cc
  mesh/draco_codec.cc
  mesh/repair.cc)
target_link_libraries(blendseg_mesh PUBLIC blendseg_common Eigen3::Eigen draco::draco
                      absl::flat_hash_map absl::str_format PRIVATE CGAL::CGAL TBB::tbb)

add_library(blendseg_patches STATIC
  patches/patch.cc
  patches/components.cc)
target_link_libraries(blendseg_patches PUBLIC blendseg_mesh)

add_library(blendseg_shapes STATIC
  shapes/shapes.cc)
target_link_libraries(blendseg_shapes PUBLIC blendseg_mesh blendseg_patches)

add_library(blendseg_curvature STATIC
  curvature/curvature.cc)
target_link_libraries(blendseg_curvature PUBLIC blendseg_mesh PRIVATE TBB::tbb)

add_library(blendseg_labelling STATIC
  labelling/initial_labelling.cc
  labelling/mrf.cc)
target_link_libraries(blendseg_labelling PUBLIC blendseg_curvature PRIVATE CGAL::CGAL)
# Boost's max-flow, inlined through CGAL's alpha expansion, trips this at -O2.
set_source_files_properties(labelling/mrf.cc PROPERTIES COMPILE_OPTIONS -Wno-maybe-uninitialized)

add_library(blendseg_superfacets STATIC
  superfacets/superfacets.cc)
target_link_libraries(blendseg_superfacets PUBLIC blendseg_labelling blendseg_patches)

add_library(blendseg_superfacet_labelling STATIC
  labelling/superfacet_labelling.cc)
target_link_libraries(blendseg_superfacet_labelling PUBLIC blendseg_superfacets blendseg_labelling)

add_library(blendseg_fitting STATIC
  fitting/face_sample.cc
  fitting/plane_fit.cc
  fitting/primitive_fit.cc)
target_link_libraries(blendseg_fitting PUBLIC blendseg_mesh blendseg_patches)

add_library(blendseg_refinement STATIC
  refinement/fit_regions.cc
  refinement/blend_roles.cc)
target_link_libraries(blendseg_refinement PUBLIC blendseg_fitting blendseg_patches
                      blendseg_labelling absl::flat_hash_map PRIVATE TBB::tbb)

# Stage 5. skeleton_start.cc instantiates CGAL's mean-curvature-flow
# skeletonization (~1.5 GB, ~26 s to compile); keep it alone in its file.
add_library(blendseg_blend_fitting STATIC
  blend_fitting/bspline.cc
  blend_fitting/fit_blends.cc
  blend_fitting/offset_start.cc
  blend_fitting/rolling_ball.cc
  blend_fitting/skeleton_start.cc)
target_link_libraries(blendseg_blend_fitting PUBLIC blendseg_patches blendseg_curvature
                      blendseg_mesh absl::flat_hash_map
                      PRIVATE CGAL::CGAL CGAL::Eigen3_support TBB::tbb)

# The accepted range of every API option (pipeline/option_ranges.h): a table
# of its own, so that both the editing and the pipeline validators use it.
add_library(blendseg_option_ranges STATIC
  pipeline/option_ranges.cc)
target_include_directories(blendseg_option_ranges PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
target_link_libraries(blendseg_option_ranges PUBLIC absl::status absl::strings absl::span)

# Stage 6: blend editing.
add_library(blendseg_editing STATIC
  editing/ball_sweep.cc
  editing/edit_blends.cc
  editing/edit_targets.cc
  editing/edit_validation.cc
  editing/new_trajectory.cc
  editing/planar_region.cc
  editing/remesh_in_steps.cc
  editing/self_intersections.cc
  editing/support_surface.cc)
target_link_libraries(blendseg_editing PUBLIC blendseg_fitting blendseg_patches blendseg_mesh blendseg_common
                      blendseg_option_ranges
                      PRIVATE absl::flat_hash_map absl::flat_hash_set CGAL::CGAL TBB::tbb)

add_library(blendseg_pipeline STATIC
  pipeline/edit.cc
  pipeline/segment.cc)
target_link_libraries(blendseg_pipeline PUBLIC blendseg_editing blendseg_blend_fitting blendseg_refinement blendseg_superfacet_labelling
                      blendseg_superfacets blendseg_fitting blendseg_patches blendseg_labelling
                      blendseg_curvature blendseg_mesh)

add_library(blendseg_lib INTERFACE)
target_link_libraries(blendseg_lib INTERFACE blendseg_pipeline blendseg_shapes)
