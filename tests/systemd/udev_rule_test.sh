#!/usr/bin/env bash
# The shipped udev rule under udev itself: each supported board (VID:PID) is emulated with
# umockdev (a USB device, its interface and its tty, as the kernel would show them in sysfs) and
# `udevadm test` runs Debian's rules plus systemd/99-qbeam-arduino.rules on it. A board must get
# the /dev/qbeam-arduino link, group dialout, mode 0660, ModemManager's ignore flag and systemd's
# tag; an adapter of another make must get none of them.
#
# udevadm test creates the links it computes, so it runs in a private mount namespace whose
# /dev, /run/udev and /etc/udev/rules.d are scratch directories (and /run is an overlay where no
# udevd ever made /run/udev, as in a container): the machine's are not touched.
# Needs root (unshare -m); exits 77 (skipped) without it.
#   udev_rule_test.sh RULES_FILE
set -euo pipefail
rules=$1
if [ "$(id -u)" -ne 0 ] || ! unshare -m true 2>/dev/null; then
  echo "needs root and mount namespaces: skipped"
  exit 77
fi
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT
mkdir -p "$tmp/rules" "$tmp/run-udev"
cp "$rules" "$tmp/rules/"

# A USB serial device as sysfs shows it: the device, its interface, its tty.
device() {  # VID PID DRIVER TTY MAJOR
  cat <<EOF
P: /devices/pci0000:00/0000:00:14.0/usb1/1-2
N: bus/usb/001/005
E: DEVNAME=/dev/bus/usb/001/005
E: DEVTYPE=usb_device
E: SUBSYSTEM=usb
A: idVendor=$1
A: idProduct=$2
A: manufacturer=Test
A: product=Board $1:$2
A: serial=0123456789
A: busnum=1
A: devnum=5

P: /devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0
E: DEVTYPE=usb_interface
E: DRIVER=$3
E: SUBSYSTEM=usb
A: bInterfaceNumber=00

P: /devices/pci0000:00/0000:00:14.0/usb1/1-2/1-2:1.0/tty/$4
N: $4
E: DEVNAME=/dev/$4
E: MAJOR=$5
E: MINOR=0
E: SUBSYSTEM=tty
A: dev=$5:0
EOF
}

# udevadm test on one emulated device, isolated; prints its output.
run_udev() {  # VID PID DRIVER TTY MAJOR
  device "$@" > "$tmp/device.umockdev"
  unshare -m sh -c '
    set -e
    tmp=$1 tty=$2
    mount --make-rprivate /
    # /dev as an overlay: the machine'"'"'s nodes readable, whatever udev writes kept in $tmp.
    mkdir -p "$tmp/pts" "$tmp/dev-up" "$tmp/dev-work"
    mount --bind /dev/pts "$tmp/pts"
    mount -t overlay overlay -o "lowerdir=/dev,upperdir=$tmp/dev-up,workdir=$tmp/dev-work" /dev
    mount --bind "$tmp/pts" /dev/pts  # umockdev emulates the ttys on ptys
    if [ ! -d /run/udev ]; then  # no udevd has run here (a container): /run as an overlay too
      mkdir -p "$tmp/run-up" "$tmp/run-work"
      mount -t overlay overlay -o "lowerdir=/run,upperdir=$tmp/run-up,workdir=$tmp/run-work" /run
      mkdir -p /run/udev
    fi
    mount --bind "$tmp/run-udev" /run/udev
    mount --bind "$tmp/rules" /etc/udev/rules.d
    umockdev-run -d "$tmp/device.umockdev" -- udevadm test --action=add "/sys/class/tty/$tty"
  ' sh "$tmp" "$4" 2>&1
}

failed=0
for board in "2341 0043 cdc_acm ttyACM0 166" "2341 0001 cdc_acm ttyACM0 166" \
             "2341 0243 cdc_acm ttyACM0 166" "2a03 0043 cdc_acm ttyACM0 166" \
             "1a86 7523 ch341 ttyUSB0 188"; do
  # shellcheck disable=SC2086
  set -- $board
  out=$(run_udev "$@")
  id="$1:$2"
  missing=0
  for want in '^DEVLINKS=.*/dev/qbeam-arduino( |$)' '^ID_MM_DEVICE_IGNORE=1$' '^TAGS=.*:systemd:' \
              "99-qbeam-arduino.rules:[0-9]+ GROUP 20$" "99-qbeam-arduino.rules:[0-9]+ MODE 0660$"; do
    if ! grep -Eq "$want" <<< "$out"; then
      echo "$id ($4): no '$want'"; missing=1; failed=1
    fi
  done
  [ "$missing" -eq 1 ] || echo "$id ($4): /dev/qbeam-arduino, dialout 0660, ModemManager ignores it, systemd tag"
done

# Another make of adapter (FTDI 0403:6001) is not the rig.
out=$(run_udev 0403 6001 ftdi_sio ttyUSB0 188)
if grep -Eq '^DEVLINKS=.*qbeam-arduino|^ID_MM_DEVICE_IGNORE=1$|99-qbeam-arduino.rules:[0-9]+ (LINK|GROUP|MODE)' <<< "$out"; then
  echo "0403:6001 (ttyUSB0): matched the rig's rule"; failed=1
else
  echo "0403:6001 (ttyUSB0): not the rig, left alone"
fi
exit "$failed"
