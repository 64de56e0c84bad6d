#!/usr/bin/env bash
# Regenerate every label file of campaigns/labels/ from the shared parts (../shared/parts), with
# the exact `ppgp label` commands. Run from anywhere; paths are taken relative to the repo root.
# Selectors are in each file's own frame and units (see MANIFEST.tsv). Built-in parts have no
# label file: a campaign selects their named features (`features = [...]`, see
# sim/evaluation/campaign.py), since their triangulation changes with the manifold3d version.
#
# The files are byte-identical on every machine with the versions of constraints.txt: faces are
# chosen in the file's frame, and gamma is summed exactly from file-frame face areas (the
# part-frame vertices differ in the last bits between OpenBLAS kernels, i.e. between CPUs).
#
#   bash campaigns/make_labels.sh            write campaigns/labels/*.labels.json
#   bash campaigns/make_labels.sh --check    regenerate into a temporary folder and compare the
#                                            bytes with the committed files (exit 1 on a difference)
set -euo pipefail
cd "$(dirname "$0")/.."
PPGP=${PPGP:-ppgp}
PARTS=../shared/parts
export OMP_NUM_THREADS=1

out=campaigns/labels
if [[ "${1:-}" == "--check" ]]; then
    out=$(mktemp -d)
    trap 'rm -rf "$out"' EXIT
fi
mkdir -p "$out"

label() {  # label PART NAME SELECTOR...: one label file, quiet unless it fails
    local part=$1 name=$2
    shift 2
    "$PPGP" label "$part" "$@" -o "$out/$name.labels.json" 2>/dev/null
}

nested() {  # nested FILE NAME then one quoted selector string per feature: NAME.nested-k = features 1..k
    local part=$1 name=$2
    shift 2
    local selectors=() k=0
    for feature in "$@"; do
        k=$((k + 1))
        read -r -a words <<< "$feature"
        selectors+=("${words[@]}")
        label "$part" "$name.nested-$k" "${selectors[@]}"
    done
}

# ---- shared12: the largest feature of each part (one private zone) --------------------------
# inches: the half-round counterbored notch in the -x end
label $PARTS/tm_featuretype.stl tm_featuretype --box -2.5 -0.8 0.49 -1.7 0.8 0.99
# millimetres: the vented servo pocket at the +y end
label $PARTS/so101_rotation_pitch.stl so101_rotation_pitch --box -60 62 -23.1 0.1 84.5 23.1
# millimetres (open mesh): the servo-horn mount, both ears with their bolt patterns
label $PARTS/koch_gripper_moving.stl koch_gripper_moving --box -5.1 -8.1 -0.1 16.1 8.6 35.6
# metres: the cylindrical peg (connector) along +x
label $PARTS/ariac_sensor.stl ariac_sensor --box 0.049 -0.026 0.009 0.076 0.026 0.061
# metres: the central hole (r 38.7 mm)
label $PARTS/ariac_gasket.stl ariac_gasket --sphere 0 0 0.0102 0.0392
# millimetres: the bore along x (r 9 mm)
label $PARTS/gello_xarm7_l4.stl gello_xarm7_l4 --box -42.1 43.3 -9.1 -25.4 61.4 9.1
# millimetres: the clevis ears with the servo-horn bolt circles
label $PARTS/gello_franka_l6.stl gello_franka_l6 --box 44 -11 -18 70 28 18
# millimetres: the servo-horn plate (T-shaped tab with four holes)
label $PARTS/gello_xarm7_l1.stl gello_xarm7_l1 --box -14.1 -16.1 28 14.1 8 67.6
# millimetres: the countersunk central bore through the flange
label $PARTS/odri_stand_attachment.stl odri_stand_attachment --box -8.5 -8.5 -11.9 8.5 8.5 -0.01
# millimetres: the rectangular shaft socket through the hub, with its fillets
label $PARTS/odri_timing_pulley_at3_t30.stl odri_timing_pulley_at3_t30 \
    --box -6.2 -10.5 -8.19 6.2 10.5 8.19
# millimetres: the two vent patterns (2 x 4 square vents in each side wall)
label $PARTS/so101_motor_holder.stl so101_motor_holder \
    --box -48 -21 -16.5 -31 -16.9 16.5 --box -48 -55.2 -16.5 -31 -51 16.5
# millimetres: the servo pocket at the -x end (with its vent grid)
label $PARTS/so101_upper_arm.stl so101_upper_arm --box -65.2 -1 -36 -38 25 32

# ---- catalogue: the other 18 shared parts, a box over the first third of the longest axis ---
# (the zone tests/test_privacy_end_to_end.py masks; campaigns/catalogue.toml)
label $PARTS/tm_angle_block.stl tm_angle_block --box -0.683 -0.014 -1.366 0.683 1.014 -0.901
label $PARTS/tm_toothed_ring.ply tm_toothed_ring --box -61.2 -1.2 -61.2 -20.0 11.2 61.2
label $PARTS/tm_octagonal_pocket_bracket.stl tm_octagonal_pocket_bracket --box -0.0023 -0.0023 -0.0023 0.0762 0.1670 0.0182
label $PARTS/tm_dowel_pin.stl tm_dowel_pin --box -3.1 -3.1 -0.6 3.1 3.1 20.3
label $PARTS/ariac_gear.stl ariac_gear --box -0.0400 -0.0400 -0.0008 -0.0131 0.0400 0.0126
label $PARTS/ariac_pulley.stl ariac_pulley --box -0.1193 -0.1193 -0.0031 0.1193 -0.0390 0.0734
label $PARTS/ariac_piston_rod.stl ariac_piston_rod --box -0.0313 -0.0274 -0.0016 0.0313 0.0280 0.0092
label $PARTS/ariac_disk.stl ariac_disk --box -0.0640 -0.0640 -0.0013 -0.0209 0.0640 0.0294
label $PARTS/ariac_pump_body.stl ariac_pump_body --box -0.0533 -0.0561 0.0039 0.0520 -0.0183 0.1161
label $PARTS/odri_stopper_bracket.stl odri_stopper_bracket --box -0.5 -0.5 -0.5 33.5 17.0 14.5
label $PARTS/odri_stand_fork.stl odri_stand_fork --box -21.2 -61.7 -16.2 21.2 -20.2 31.2
label $PARTS/odri_camera_mount.stl odri_camera_mount --box -28.0 -70.2 -57.6 28.0 -34.3 36.4
label $PARTS/odri_frame_connector.stl odri_frame_connector --box -57.3 -51.1 -26.1 -18.7 51.1 21.1
label $PARTS/odri_solo12_upper_leg.stl odri_solo12_upper_leg --box -0.0242 -0.0034 -0.1840 0.0242 0.0394 -0.1162
label $PARTS/so101_leader_handle.stl so101_leader_handle --box -94.8 -13.4 35.8 -64.5 13.4 97.6
label $PARTS/so_d435_wrist_mount.stl so_d435_wrist_mount --box -17.4 173.7 291.7 9.7 212.0 359.2
label $PARTS/gello_gripper_handle.stl gello_gripper_handle --box -73.9 -22.4 -21.9 -43.0 52.5 21.9
label $PARTS/koch_shoulder_to_elbow.stl koch_shoulder_to_elbow --box -23.3 -14.3 -14.3 23.3 31.0 14.3

# ---- nested sequences (Figure 6): features 1, 1+2, ..., 1..5 -------------------------------
# notch; cross bore along y; counterbored holes row y = +1; row y = -1; raised slotted platform
nested $PARTS/tm_featuretype.stl tm_featuretype \
    "--box -2.5 -0.8 0.49 -1.7 0.8 0.99" \
    "--box -0.76 -1.24 0.3 -0.36 1.24 0.7" \
    "--box -2.49 0.7 0.001 2.45 1.24 0.999" \
    "--box -2.49 -1.24 0.001 2.45 -0.7 0.999" \
    "--box -2.6 -1.3 1.001 2.6 1.3 1.4"
# shaft socket; bolt hole x = +8; bolt hole x = -8; upper hub and flange; lower hub and flange
nested $PARTS/odri_timing_pulley_at3_t30.stl odri_timing_pulley_at3_t30 \
    "--box -6.2 -10.5 -8.19 6.2 10.5 8.19" \
    "--box 6.2 -1.8 -8.19 9.8 1.8 8.19" \
    "--box -9.8 -1.8 -8.19 -6.2 1.8 8.19" \
    "--box -14.6 -14.6 4.0 14.6 14.6 8.19" \
    "--box -14.6 -14.6 -8.19 14.6 14.6 -4.0"
# countersunk bore; post +y; post -y; bottom spigot; bottom mounting face
nested $PARTS/odri_stand_attachment.stl odri_stand_attachment \
    "--box -8.5 -8.5 -11.9 8.5 8.5 -0.01" \
    "--box -10 8.5 0.01 10 20.1 22.6" \
    "--box -10 -20.1 0.01 10 -8.5 22.6" \
    "--box -20.1 -20.1 -17.1 20.1 20.1 -12.01" \
    "--box -20.1 -20.1 -12.01 20.1 20.1 -11.99"

if [[ "$out" != campaigns/labels ]]; then
    status=0
    for file in "$out"/*.labels.json; do
        name=$(basename "$file")
        if ! cmp -s "$file" "campaigns/labels/$name"; then
            echo "differs from the committed file: campaigns/labels/$name" >&2
            status=1
        fi
    done
    committed=$(ls campaigns/labels/*.labels.json | wc -l)
    made=$(ls "$out"/*.labels.json | wc -l)
    if [[ $committed -ne $made ]]; then
        echo "campaigns/labels holds $committed label files, the script makes $made" >&2
        status=1
    fi
    [[ $status -eq 0 ]] && echo "all $made label files regenerate byte-identical"
    exit $status
fi
