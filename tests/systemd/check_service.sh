#!/usr/bin/env bash
# The service files as shipped: the unit verifies, its exposure is 2.5 or lower, the install
# puts every file in its FHS place, and the Debian package holds them with its scripts.
#   check_service.sh verify|security|install|package BUILD_DIR QBEAMD
set -euo pipefail
what=$1
build=$2
qbeamd=$3
unit="$build/systemd/qbeamd.service"
# The dashboard is installed when it was built (the build tree's web/dist, the CMake target web).
web=""
[ -f "$build/web/dist/index.html" ] && web="usr/share/qbeam/web/index.html usr/share/qbeam/web/vendor/uPlot.esm.js"
tmp=$(mktemp -d)
trap 'rm -rf "$tmp"' EXIT

case "$what" in
  verify)
    # verify needs ExecStart's binary to exist: point the shipped unit at the built one.
    sed "s|^ExecStart=[^ ]*|ExecStart=$qbeamd|" "$unit" > "$tmp/qbeamd.service"
    out=$(systemd-analyze verify "$tmp/qbeamd.service" 2>&1) || { echo "$out"; exit 1; }
    if [ -n "$out" ]; then echo "$out"; echo "systemd-analyze verify printed warnings"; exit 1; fi
    grep -q '^Type=notify$' "$unit"
    grep -q '^WatchdogSec=' "$unit"
    # The tty drivers' modules load before DeviceAllow= resolves char-ttyACM and char-ttyUSB.
    for m in cdc_acm usbserial; do
      grep -Eq "^Wants=.*modprobe@$m\.service" "$unit" && grep -Eq "^After=.*modprobe@$m\.service" "$unit" ||
        { echo "the unit does not load $m before it starts (DeviceAllow=char-tty... needs it)"; exit 1; }
    done
    if grep -Eq '^(RestrictRealtime|PrivateDevices|CPUSchedulingPolicy)=' "$unit"; then
      echo "the unit sets a key that forbids SCHED_FIFO, hides the Arduino or makes every thread FIFO"
      exit 1
    fi
    echo "systemd-analyze verify: clean"
    ;;
  security)
    out=$(systemd-analyze security --offline=true "$unit" 2>&1)
    echo "$out" | tail -1
    score=$(echo "$out" | sed -n 's/.*Overall exposure level for qbeamd.service: \([0-9.]*\).*/\1/p')
    [ -n "$score" ] || { echo "$out"; echo "no exposure level"; exit 1; }
    awk -v s="$score" 'BEGIN { exit !(s <= 2.5) }' || { echo "exposure $score is above 2.5"; exit 1; }
    ;;
  install)
    DESTDIR="$tmp/root" cmake --install "$build" > /dev/null
    for f in usr/bin/qbeamd usr/lib/systemd/system/qbeamd.service usr/lib/sysusers.d/qbeam.conf \
             usr/lib/tmpfiles.d/qbeam.conf usr/lib/udev/rules.d/99-qbeam-arduino.rules \
             etc/qbeam/qbeamd.json usr/share/doc/qbeam/docs/INSTALL.md usr/share/doc/qbeam/docs/HARDWARE.md \
             usr/share/man/man1/qbeamd.1.gz usr/share/bash-completion/completions/qbeamd \
             usr/share/doc/qbeam/docs/PARAMETERS.md usr/share/doc/qbeam/README.md $web; do
      [ -f "$tmp/root/$f" ] || { echo "missing after install: /$f"; exit 1; }
    done
    grep -q '^ExecStart=/usr/bin/qbeamd serve --config /etc/qbeam/qbeamd.json$' \
      "$tmp/root/usr/lib/systemd/system/qbeamd.service"
    # The shipped config is one the daemon accepts.
    "$qbeamd" serve --config "$tmp/root/etc/qbeam/qbeamd.json" --http off \
      --state-dir "$tmp/state" --set serve.duration_s=0.5 --set serve.lock_memory=false 2> "$tmp/log" ||
      { cat "$tmp/log"; exit 1; }
    # sysusers: the user, in dialout; udev: both boards, the symlink, systemd's tag.
    grep -q '^u qbeam ' "$tmp/root/usr/lib/sysusers.d/qbeam.conf"
    grep -q '^m qbeam dialout$' "$tmp/root/usr/lib/sysusers.d/qbeam.conf"
    rules="$tmp/root/usr/lib/udev/rules.d/99-qbeam-arduino.rules"
    for id in '"2341".*"0043"' '"2341".*"0001"' '"2341".*"0243"' '"2a03".*"0043"' '"1a86".*"7523"'; do
      grep -E "idVendor}==$id" "$rules" | grep 'SYMLINK+="qbeam-arduino"' |
        grep -q 'ENV{ID_MM_DEVICE_IGNORE}="1"' || { echo "udev: no rule for $id"; exit 1; }
    done
    [ "$(grep -c '^SUBSYSTEM.*TAG+="systemd"' "$rules")" -eq 5 ]
    # Every relative link of the installed documents reaches an installed file.
    doc="$tmp/root/usr/share/doc/qbeam"
    broken=0
    while IFS= read -r md; do
      for target in $(grep -oE '\]\([^)#: ]+' "$md" | sed 's/^](//'); do
        case "$target" in http*|mailto*) continue ;; esac
        [ -e "$(dirname "$md")/$target" ] || { echo "broken link in ${md#"$doc"/}: $target"; broken=1; }
      done
    done < <(find "$doc" -name '*.md')
    [ "$broken" -eq 0 ] || exit 1
    echo "install: every file in place"
    ;;
  package)
    (cd "$tmp" && cpack -G DEB --config "$build/CPackConfig.cmake" -B "$tmp/out" > "$tmp/cpack.log") ||
      { cat "$tmp/cpack.log"; exit 1; }
    deb=$(ls "$tmp"/out/*.deb)
    dpkg-deb -c "$deb" | awk '{print $6}' | sed 's|^\./|/|' > "$tmp/files"
    for f in /usr/bin/qbeamd /usr/lib/systemd/system/qbeamd.service /usr/lib/sysusers.d/qbeam.conf \
             /usr/lib/tmpfiles.d/qbeam.conf /usr/lib/udev/rules.d/99-qbeam-arduino.rules \
             /etc/qbeam/qbeamd.json /usr/share/doc/qbeam/docs/INSTALL.md $(for w in $web; do echo "/$w"; done); do
      grep -qx "$f" "$tmp/files" || { echo "not in the package: $f"; cat "$tmp/files"; exit 1; }
    done
    dpkg-deb -e "$deb" "$tmp/control"
    grep -qx '/etc/qbeam/qbeamd.json' "$tmp/control/conffiles"
    depends=$(sed -n 's/^Depends: //p' "$tmp/control/control")
    for d in systemd udev init-system-helpers libc6 libcpp-httplib0.11 libsystemd0 libstdc++6; do
      echo "$depends" | grep -q "$d" || { echo "Depends lacks $d: $depends"; exit 1; }
    done
    grep -q 'systemd-sysusers' "$tmp/control/postinst"
    grep -q 'udevadm control --reload-rules' "$tmp/control/postinst"
    grep -q 'daemon-reload' "$tmp/control/postinst"
    if grep -Eq '(systemctl|deb-systemd-helper) enable' "$tmp/control/postinst"; then
      echo "postinst enables the service; that is left to the user"; exit 1
    fi
    grep -q "deb-systemd-invoke stop 'qbeamd.service'" "$tmp/control/prerm"
    grep -q "deb-systemd-helper purge 'qbeamd.service'" "$tmp/control/postrm"
    for s in postinst prerm postrm; do sh -n "$tmp/control/$s"; done
    # The manual page and the completion, and Debian's files for a native package.
    for f in /usr/share/man/man1/qbeamd.1.gz /usr/share/bash-completion/completions/qbeamd \
             /usr/share/doc/qbeam/copyright /usr/share/doc/qbeam/changelog.gz; do
      grep -qx "$f" "$tmp/files" || { echo "not in the package: $f"; exit 1; }
    done
    # The packaged binary is stripped and hardened as dpkg-buildflags would build it. A sanitized
    # build (the asan and tsan presets) is not hardened and not what is shipped: its package is
    # checked for its files and scripts only.
    dpkg-deb -x "$deb" "$tmp/root"
    if grep -Eq '^QBEAM_SANITIZE:STRING=.+' "$build/CMakeCache.txt"; then
      echo "package: $(basename "$deb") (a sanitized build: hardening and lintian are the release build's checks)"
      exit 0
    fi
    bin="$tmp/root/usr/bin/qbeamd"
    readelf -S -d -l -h "$bin" > "$tmp/elf"
    if grep -q '\.debug_info' "$tmp/elf"; then echo "qbeamd is not stripped"; exit 1; fi
    grep -q 'BIND_NOW' "$tmp/elf" || { echo "qbeamd: no -z now"; exit 1; }
    grep -q 'GNU_RELRO' "$tmp/elf" || { echo "qbeamd: no RELRO"; exit 1; }
    grep -q 'DYN (Position-Independent Executable' "$tmp/elf" || { echo "qbeamd: not PIE"; exit 1; }
    nm -D "$bin" > "$tmp/symbols"  # a file: grep -q ending a pipe early fails it under pipefail
    grep -q '__stack_chk_fail' "$tmp/symbols" || { echo "qbeamd: no stack protector"; exit 1; }
    grep -Eq '__[a-z]+_chk@' "$tmp/symbols" || { echo "qbeamd: no fortified calls (_FORTIFY_SOURCE)"; exit 1; }
    # The man page renders without a warning, and the completion is valid bash.
    if command -v groff >/dev/null; then
      warnings=$(zcat "$tmp/root/usr/share/man/man1/qbeamd.1.gz" | groff -man -Tutf8 -ww -z 2>&1)
      [ -z "$warnings" ] || { echo "qbeamd(1): $warnings"; exit 1; }
    fi
    bash -n "$tmp/root/usr/share/bash-completion/completions/qbeamd"
    # lintian, Debian's own package checker: no error and no warning.
    if command -v lintian >/dev/null; then
      report=$(lintian --tag-display-limit 0 "$deb" 2>&1 | grep -v 'running with root privileges' || true)
      if echo "$report" | grep -Eq '^[EW]: '; then echo "lintian:"; echo "$report"; exit 1; fi
      echo "lintian: no error, no warning"
    fi
    echo "package: $(basename "$deb"), Depends: $depends"
    ;;
  *) echo "check_service.sh: unknown check $what" >&2; exit 2 ;;
esac
