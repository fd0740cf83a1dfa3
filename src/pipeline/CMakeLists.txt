# Module pipeline: the per-pair face distance pipeline, its thread, output and summary.
stereodist_add_library(pipeline
  SRCS face_pipeline.cpp face_finder.cpp face_measurer.cpp sync_stage.cpp lazy_frame.cpp
       tracker.cpp output.cpp runner.cpp annotate.cpp sync.cpp health.cpp consumers.cpp
  PUBLIC stereodist_stereo stereodist_detect stereodist_capture stereodist_io stereodist_base
         opencv_core
  PRIVATE opencv_imgproc Eigen3::Eigen fmt::fmt)
