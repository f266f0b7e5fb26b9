# Build with Debian's Arduino toolchain:
#   apt install arduino-mk arduino-core-avr gcc-avr avr-libc
#   make -C firmware/analyzer            (make upload to flash an Uno)
BOARD_TAG = uno
ARDUINO_DIR ?= /usr/share/arduino
# Debian's core (1.8.7) with gcc-avr 5.4 lacks DECIMAL_DIG in WString.cpp
CPPFLAGS += -DDECIMAL_DIG=17
include $(ARDUINO_DIR)/Arduino.mk
