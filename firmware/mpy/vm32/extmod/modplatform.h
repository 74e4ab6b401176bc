// SPDX-License-Identifier: MIT
// Stand-in for MicroPython's extmod/modplatform.h, which py/modsys.c includes and the
// sdist does not ship: only the names that py/ uses.
#ifndef WNCS_VM32_MODPLATFORM_H
#define WNCS_VM32_MODPLATFORM_H
#define MICROPY_PLATFORM_ARCH "x86"
#define MICROPY_PLATFORM_SYSTEM "wncs-vm32"
#define MICROPY_PLATFORM_COMPILER "GCC"
#define MICROPY_PLATFORM_LIBC_LIB ""
#define MICROPY_PLATFORM_LIBC_VER ""
#define MICROPY_PLATFORM_VERSION ""
#endif
