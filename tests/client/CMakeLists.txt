# tests/client: the reference client (client/) and the deployment checks.

# Unit tests: JSON writer, result.json, --option, progress display, CLI usage.
blendseg_add_test(client_unit_test
  SOURCES result_json_test.cc option_path_test.cc progress_test.cc trajectories_ply_test.cc
          view_command_test.cc
  LIBS blendseg_client_lib
  LABELS client)

# Integration: the client library against an in-process server.
blendseg_add_test(client_integration_test
  SOURCES segment_command_test.cc retry_test.cc
  LIBS blendseg_client_lib blendseg_server_lib
  LABELS client integration)

# End to end: the built `blendseg` binary against an in-process server.
blendseg_add_test(client_binary_test
  SOURCES cli_binary_test.cc
  LIBS blendseg_client_lib blendseg_server_lib
  LABELS client integration)
target_compile_definitions(client_binary_test PRIVATE
  BLENDSEG_CLI_PATH="$<TARGET_FILE:blendseg>")
add_dependencies(client_binary_test blendseg)

# Load and fault test: `blendseg load` against an in-process server.
blendseg_add_test(client_load_test
  SOURCES load_test.cc
  LIBS blendseg_client_lib blendseg_server_lib
  LABELS client integration)

# The runtime stage of deploy/Dockerfile must name exactly the Debian
# packages of the shared libraries the two binaries load (ldd + dpkg -S).
# Not meaningful for sanitizer builds (libasan/libubsan are not shipped).
if(NOT BLENDSEG_SANITIZE)
  add_test(NAME deploy_dockerfile_runtime_packages
    COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check-dockerfile.sh
            $<TARGET_FILE:blendseg-server> $<TARGET_FILE:blendseg>)
  set_tests_properties(deploy_dockerfile_runtime_packages PROPERTIES LABELS "client;deploy")
endif()

# Integration: `blendseg edit` (RunCli) against an in-process server: the
# files it writes, errors, retries and usage.
blendseg_add_test(edit_command_test
  SOURCES edit_command_test.cc
  LIBS blendseg_client_lib blendseg_server_lib
  LABELS client integration)

# In a real browser: the `blendseg view` page of the sample part (segment) and
# of an edit, in headless Chromium with software WebGL (tests/browser/). Skipped
# (exit 77) with a message when chromium-headless-shell or libjs-three is not
# installed; deploy/install-deps.sh installs both.
foreach(case segment edit)
  add_test(NAME browser_view_${case}
    COMMAND /usr/bin/python3 ${PROJECT_SOURCE_DIR}/tests/browser/view_test.py ${case}
            --blendseg $<TARGET_FILE:blendseg> --server $<TARGET_FILE:blendseg-server>
            --work ${CMAKE_CURRENT_BINARY_DIR}/browser_view_${case})
  set_tests_properties(browser_view_${case} PROPERTIES
    LABELS "browser;client" SKIP_RETURN_CODE 77 TIMEOUT 300)
endforeach()
