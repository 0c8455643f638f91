# The target loop of a checkout: the package's harness (adaptive_of/harness/) built around
# the generated controller in ../generated (or GEN=...).
#   make -C codegen                       # cmg_rotor, double and float
#   make -C codegen DESIGN=mine GEN=/path # another design's generated folder
HARNESS = ../adaptive_of/harness
include $(HARNESS)/Makefile
