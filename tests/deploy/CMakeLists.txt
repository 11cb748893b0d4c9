# tests/deploy: offline checks of the Kubernetes manifests in deploy/k8s
# (deploy/check-k8s.sh; python3 with PyYAML, and kubectl kustomize when
# kubectl is installed). A missing tool makes the script exit 77, which ctest
# reports as skipped, with the reason in the output.

# The manifests, as they are and with each optional component, against the
# built server's flags and deploy/Dockerfile.
add_test(NAME deploy_k8s_manifests
  COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check-k8s.sh $<TARGET_FILE:blendseg-server>)

# The check itself: broken copies of the manifests, one breakage each, must
# each be reported.
add_test(NAME deploy_k8s_check_selftest
  COMMAND bash ${PROJECT_SOURCE_DIR}/deploy/check-k8s.sh --self-test
          $<TARGET_FILE:blendseg-server>)

set_tests_properties(deploy_k8s_manifests deploy_k8s_check_selftest PROPERTIES
  LABELS deploy
  SKIP_RETURN_CODE 77
  TIMEOUT 300)
