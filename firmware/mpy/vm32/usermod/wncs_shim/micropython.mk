# SPDX-License-Identifier: MIT
# wncs_shim as a user C module of a MicroPython port: make USER_C_MODULES=<this repo>/firmware/mpy/vm32/usermod
WNCS_SHIM_DIR := $(USERMOD_DIR)
SRC_USERMOD_C += $(WNCS_SHIM_DIR)/modwncs_shim.c
