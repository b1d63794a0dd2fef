# Build the C example against the tmnet-lite C API (static library).
#
#   make                 # cargo build --release -p tmnet-lite-capi, then cc reconstruct.c
#   make SKIP_CARGO=1    # the library is already built
#   make run             # reconstruct MODEL (default models/tmnet-lite-default.tmw) on IMAGE
#   make clean
#
# Variables: CC, CFLAGS, LDFLAGS, BUILD (output dir), TARGET_DIR (cargo's, default
# $CARGO_TARGET_DIR or ../../target), PROFILE (release), LINK=shared to link libtmnet_lite_capi.so.

ROOT       := $(abspath ../..)
TARGET_DIR ?= $(if $(CARGO_TARGET_DIR),$(CARGO_TARGET_DIR),$(ROOT)/target)
PROFILE    ?= release
BUILD      ?= .
CC         ?= cc
CFLAGS     ?= -O2 -g
# Always added, also when CFLAGS is given on the command line.
ALL_CFLAGS := -std=c11 -Wall -Wextra -Wpedantic -Werror -I$(ROOT)/capi/include
LINK       ?= static

LIBDIR     := $(TARGET_DIR)/$(PROFILE)
STATIC_LIB := $(LIBDIR)/libtmnet_lite_capi.a
# What a Rust staticlib needs from the system on Linux (`cargo rustc -- --print native-static-libs`).
SYS_LIBS   := -lpthread -ldl -lm -lrt -lutil

ifeq ($(LINK),shared)
  LIB_DEP  := $(LIBDIR)/libtmnet_lite_capi.so
  LIB_LINK := -L$(LIBDIR) -ltmnet_lite_capi -Wl,-rpath,$(LIBDIR) -lm
else
  LIB_DEP  := $(STATIC_LIB)
  LIB_LINK := $(STATIC_LIB) $(SYS_LIBS)
endif

MODEL ?= $(ROOT)/models/tmnet-lite-default.tmw
IMAGE ?= input.pam
OUT   ?= $(BUILD)/out.obj

.PHONY: all run clean FORCE
all: $(BUILD)/reconstruct

# SKIP_CARGO=1: the library is already built (scripts/test-c.sh); otherwise cargo (a no-op when
# the library is up to date) runs first.
ifeq ($(SKIP_CARGO),1)
$(LIB_DEP):
	@test -f $@ || { echo "missing $@: cargo build --release -p tmnet-lite-capi" >&2; exit 1; }
else
$(LIB_DEP): FORCE
	cd $(ROOT) && cargo build $(if $(filter release,$(PROFILE)),--release,) -p tmnet-lite-capi --lib
FORCE:
endif

$(BUILD)/reconstruct: reconstruct.c $(ROOT)/capi/include/tmnet_lite.h $(LIB_DEP)
	@mkdir -p $(BUILD)
	$(CC) $(ALL_CFLAGS) $(CFLAGS) -o $@ reconstruct.c $(LDFLAGS) $(LIB_LINK)

run: $(BUILD)/reconstruct
	$(BUILD)/reconstruct $(MODEL) $(IMAGE) $(OUT)

clean:
	rm -f $(BUILD)/reconstruct $(BUILD)/out.obj
