# tests/mesh: readers/writers, Draco codec, validation/repair, face graph.
blendseg_add_test(mesh_io_test SOURCES mesh_io_test.cc LIBS blendseg_mesh LABELS mesh)
blendseg_add_test(draco_codec_test SOURCES draco_codec_test.cc LIBS blendseg_mesh LABELS mesh)
blendseg_add_test(mesh_repair_test SOURCES repair_test.cc LIBS blendseg_mesh LABELS mesh)
blendseg_add_test(face_graph_test SOURCES face_graph_test.cc LIBS blendseg_mesh LABELS mesh)
blendseg_add_test(noise_test SOURCES noise_test.cc LIBS blendseg_mesh blendseg_shapes LABELS mesh)
blendseg_add_test(part_scale_test SOURCES part_scale_test.cc LIBS blendseg_mesh blendseg_shapes LABELS mesh)
