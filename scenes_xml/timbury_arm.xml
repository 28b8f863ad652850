<?xml version="1.0"?>
<!--
  Timbury's arm: a 112-quad control mesh (scenes_xml/data/timbury_arm.obj, written by
  mi_gems.geometry.models.arm) turned into a Catmull-Clark limit surface by the
  catmullclark shape, refined per patch and per direction until every edge is within
  max_error_px of the limit surface on screen, under Timbury's fp16 sky.  Its sequence
  (timbury_arm.anim.json) bends the elbow by dual quaternion skinning, with a biceps
  blend shape following the elbow angle (render it with mi-gems animate, 24 frames).
  The still is posed by the same sequence at pose_time (the elbow bent by 45 deg);
  mi-gems animate starts from the rest pose in the OBJ.  Lighting: the sky as a cool fill,
  a warm spot from the front left (a pool of light, the arm's shadow on the ground), a pale rim from behind.
  Switches: -D subdivision=adaptive|uniform -D level=N -D max_error_px=E -D pose_time=T
-->
<scene version="3.0.0">
    <default name="spp" value="32"/>
    <default name="width" value="160"/>
    <default name="height" value="112"/>
    <default name="subdivision" value="adaptive"/>
    <default name="max_error_px" value="1.0"/>
    <default name="level" value="3"/>
    <default name="max_level" value="6"/>
    <default name="max_depth" value="4"/>
    <default name="pose_time" value="0.5"/>
    <default name="sky" value="0.35"/>

    <integrator type="path">
        <integer name="max_depth" value="$max_depth"/>
    </integrator>

    <sensor type="perspective" id="camera">
        <float name="fov" value="42"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="0.36, -0.98, 0.24" target="0.33, 0.0, 0.11" up="0, 0, 1"/>
        </transform>
        <sampler type="independent">
            <integer name="sample_count" value="$spp"/>
        </sampler>
        <film type="hdrfilm">
            <integer name="width" value="$width"/>
            <integer name="height" value="$height"/>
            <rfilter type="gaussian"/>
        </film>
    </sensor>

    <!-- a cool sky as fill, a warm spot from the front left as key, a pale rim from above behind -->
    <emitter type="envmap">
        <string name="filename" value="data/timbury_sky.exr"/>
        <float name="scale" value="$sky"/>
        <transform name="to_world">
            <rotate x="1" angle="90"/>
            <rotate z="1" angle="-60"/>
        </transform>
    </emitter>

    <emitter type="spot">
        <transform name="to_world">
            <lookat origin="-0.55, -0.85, 1.05" target="0.33, 0.05, 0.02" up="0, 0, 1"/>
        </transform>
        <rgb name="intensity" value="11.5, 9.0, 6.6"/>
        <float name="cutoff_angle" value="30"/>
        <float name="beam_width" value="16"/>
    </emitter>

    <emitter type="directional">
        <vector name="direction" value="-0.25, -0.45, -0.86"/>
        <rgb name="irradiance" value="0.7, 0.78, 0.9"/>
    </emitter>

    <bsdf type="roughplastic" id="skin">
        <float name="alpha" value="0.3"/>
        <float name="int_ior" value="1.4"/>
        <texture type="checkerboard" name="diffuse_reflectance">
            <rgb name="color0" value="0.66, 0.43, 0.33"/>
            <rgb name="color1" value="0.58, 0.37, 0.28"/>
            <transform name="to_uv">
                <scale x="16" y="24"/>
            </transform>
        </texture>
    </bsdf>

    <shape type="catmullclark" id="arm">
        <string name="filename" value="data/timbury_arm.obj"/>
        <string name="pose" value="timbury_arm.anim.json"/>
        <float name="pose_time" value="$pose_time"/>
        <string name="mode" value="$subdivision"/>
        <float name="max_error_px" value="$max_error_px"/>
        <integer name="level" value="$level"/>
        <integer name="max_level" value="$max_level"/>
        <ref id="camera" name="sensor"/>
        <ref id="skin"/>
    </shape>

    <shape type="rectangle" id="ground">
        <transform name="to_world">
            <scale value="30"/>
            <translate x="0.4" y="20.0" z="-0.075"/>
        </transform>
        <bsdf type="diffuse">
            <rgb name="reflectance" value="0.24, 0.21, 0.19"/>
        </bsdf>
    </shape>
</scene>
