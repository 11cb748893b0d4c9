# buf configuration for linting the public API (proto/), used by
# deploy/lint-proto.sh. The module root is proto/ (passed on the command line),
# so file paths and package names are checked relative to it
# (blendseg/v1/blendseg.proto declares package blendseg.v1).
version: v2
lint:
  use:
    - STANDARD
breaking:
  use:
    - FILE
