# Build the C example actuator against the actuator library:
#   make -C examples/c_actuator
# The program lands in target/c_actuator/beam, where configs/c-actuator.toml
# starts it.
ROOT := $(abspath ../..)
LIBDIR := $(ROOT)/target/release
OUT := $(ROOT)/target/c_actuator
CFLAGS ?= -O2
CFLAGS += -std=c11 -Wall -Wextra -Werror -I$(ROOT)/actuator/include

$(OUT)/beam: beam.c $(ROOT)/actuator/include/nbeam_actuator.h $(LIBDIR)/libnbeam_actuator.so
	mkdir -p $(OUT)
	$(CC) $(CFLAGS) beam.c -L$(LIBDIR) -lnbeam_actuator -Wl,-rpath,$(LIBDIR) -lm -o $@

$(LIBDIR)/libnbeam_actuator.so: FORCE
	cd $(ROOT) && cargo build --release --locked -p nbeam-actuator

FORCE:
.PHONY: FORCE
