# tests/editing: stage 6, blend editing.
add_executable(blendseg-edit-local edit_local_tool.cc)
target_link_libraries(blendseg-edit-local PRIVATE blendseg_lib absl::strings CGAL::CGAL)

blendseg_add_test(edit_blends_test SOURCES edit_blends_test.cc LIBS blendseg_lib LABELS editing)
blendseg_add_test(planar_region_test SOURCES planar_region_test.cc LIBS blendseg_lib CGAL::CGAL LABELS editing)
