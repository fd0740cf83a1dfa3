# Module web: the page served by `run --http` and `record --calibration --http`, on the
# service module's HTTP server. The page's files are embedded into the library at build time.
set(WEB_ASSET_NAMES kIndexHtml kAppJs kStyleCss)
set(WEB_ASSET_FILES
  ${CMAKE_CURRENT_SOURCE_DIR}/assets/index.html
  ${CMAKE_CURRENT_SOURCE_DIR}/assets/app.js
  ${CMAKE_CURRENT_SOURCE_DIR}/assets/style.css)
set(WEB_ASSETS_HEADER ${CMAKE_CURRENT_BINARY_DIR}/generated/stereodist_web_assets.h)
string(REPLACE ";" "|" WEB_ASSET_NAMES_ARG "${WEB_ASSET_NAMES}")
string(REPLACE ";" "|" WEB_ASSET_FILES_ARG "${WEB_ASSET_FILES}")
add_custom_command(
  OUTPUT ${WEB_ASSETS_HEADER}
  COMMAND ${CMAKE_COMMAND} -DOUT=${WEB_ASSETS_HEADER} -DNAMES=${WEB_ASSET_NAMES_ARG}
          -DFILES=${WEB_ASSET_FILES_ARG} -P ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  DEPENDS ${WEB_ASSET_FILES} ${CMAKE_CURRENT_SOURCE_DIR}/embed_assets.cmake
  COMMENT "Embedding the web page"
  VERBATIM)
stereodist_add_library(web
  SRCS frame_slot.cpp event_hub.cpp web_server.cpp run_monitor.cpp rect_check.cpp
       calib_assistant.cpp ${WEB_ASSETS_HEADER}
  PUBLIC stereodist_service stereodist_pipeline stereodist_calib stereodist_capture stereodist_base
         nlohmann_json::nlohmann_json
  PRIVATE opencv_imgproc opencv_calib3d fmt::fmt)
target_include_directories(stereodist_web PRIVATE ${CMAKE_CURRENT_BINARY_DIR}/generated)
