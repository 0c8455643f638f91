# The target loop of a checkout: the package's harness (adaptive_of/codegen/harness/) built around
# the generated controller in ../generated (or GEN=...).
#   make -C codegen                       # cmg_rotor, double and float
#   make -C codegen DESIGN=mine GEN=/path # another design's generated folder
HARNESS = ../adaptive_of/codegen/harness
include $(HARNESS)/Makefile
