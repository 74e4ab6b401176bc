// SPDX-License-Identifier: MIT
// qstrs specific to the wncs 32-bit VM port (none beyond those the sources use)
