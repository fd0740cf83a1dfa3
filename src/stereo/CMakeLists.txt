# Module stereo: rectification, disparity inside face regions, depth and its uncertainty.
stereodist_add_library(stereo
  SRCS rectifier.cpp remap.cpp roi_disparity.cpp roi_disparity_plan.cpp roi_disparity_coarse.cpp
       roi_disparity_dense.cpp roi_disparity_refine.cpp depth.cpp face_motion.cpp inner_patch.cpp
       order_statistic.cpp
       simd.cpp
  PUBLIC stereodist_io stereodist_base opencv_core
  PRIVATE opencv_imgproc opencv_calib3d Eigen3::Eigen)
