blendseg_add_test(rolling_ball_test SOURCES rolling_ball_test.cc LIBS blendseg_blend_fitting
                  LABELS blend_fitting)
blendseg_add_test(bspline_test SOURCES bspline_test.cc LIBS blendseg_blend_fitting
                  LABELS blend_fitting)
blendseg_add_test(skeleton_start_test SOURCES skeleton_start_test.cc LIBS blendseg_blend_fitting
                  LABELS blend_fitting)
blendseg_add_test(skeleton_start_gt_test SOURCES skeleton_start_gt_test.cc
                  LIBS blendseg_blend_fitting absl::strings LABELS blend_fitting)
blendseg_add_test(fit_blends_test SOURCES fit_blends_test.cc LIBS blendseg_blend_fitting
                  LABELS blend_fitting)
