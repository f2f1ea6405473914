# PROTOCOL.md v1 val split: the stereo folders every val evaluation reads. Sourced by the
# eval scripts; sets `val_scenes` from `$data` (the shared data folder).
s="$data/stereo"
val_scenes=("$s/middlebury2014q/ArtL" "$s/middlebury2014q/Piano" "$s/middlebury2014q/PianoL"
            "$s/middlebury2014q/Playtable" "$s/middlebury2014q/PlaytableP" "$s/middlebury2014h/ArtL"
            "$s/middlebury2003" "$s/flyingthings3d/frames_cleanpass/TEST")
