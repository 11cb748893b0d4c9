# tests/editing: stage 6, blend editing.
add_executable(blendseg-edit-local edit_local_tool.cc)
target_link_libraries(blendseg-edit-local PRIVATE blendseg_lib absl::strings CGAL::CGAL)
# How long the edit stage runs past a deadline, for every deadline position.
add_executable(blendseg-edit-cancel-sweep edit_cancel_sweep_tool.cc)
target_link_libraries(blendseg-edit-cancel-sweep PRIVATE blendseg_lib)

blendseg_add_test(edit_blends_test SOURCES edit_blends_test.cc LIBS blendseg_lib LABELS editing)
blendseg_add_test(planar_region_test SOURCES planar_region_test.cc LIBS blendseg_lib CGAL::CGAL LABELS editing)
blendseg_add_test(self_intersections_test SOURCES self_intersections_test.cc LIBS blendseg_lib CGAL::CGAL LABELS editing)
blendseg_add_test(remesh_in_steps_test SOURCES remesh_in_steps_test.cc LIBS blendseg_lib CGAL::CGAL LABELS editing)
