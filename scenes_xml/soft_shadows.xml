<?xml version="1.0"?>
<!--
  Soft shadows as Timbury and Nalu made them: Timbury's arm (the catmullclark limit surface
  of data/soft_shadows_arm.obj, a 112-quad control mesh with UVs and a seam, posed by
  `python -m mi_gems.validation.soft_shadows_scene`) on a ground plane under a spot light.

    -D shadows=pcf    the shadowmap emitter: depth map + PCF (filter=hard|pcf|pcss, taps,
                      pattern, radius, resolution, light_radius for pcss, bias, slope_bias)
    -D shadows=tsd    the same, the arm shaded by texture-space diffusion (tsd_profile=
                      gaussian|skin, tsd_sigma, tsd_resolution, tsd_seams=none|dilate|normalize,
                      mm_per_unit); the ground keeps filter
    -D shadows=rays   the same spot light, shadows ray traced (hard)
    -D shadows=area   reference (a): path-traced disc light of radius light_radius in the
                      spot's place, radiance disc_radiance = intensity / (pi light_radius^2)
                      (give both: XML cannot derive one), so it emits the spot's I cos(theta)
    -D shadows=sss    reference (b): volpath, the arm a rough dielectric (eta 1.4) over a
                      homogeneous medium of Jensen et al.'s skin (mm^-1, times mm_per_unit),
                      the spot light (max_depth 128)

  The spot light projects data/soft_shadows_cos.exr (cos theta over its cone), so that it
  emits what the disc emits: the two lights differ only in size.  The skin of every mode but
  sss is a roughplastic of the skin medium's diffuse reflectance (dipole R_d).
  Units: metres for the shadows; mm_per_unit sets the skin's scale (100: a figurine, the
  arm 74 mm long, so that subsurface scattering shows at this image size).
-->
<scene version="3.0.0">
    <default name="spp" value="16"/>
    <default name="width" value="256"/>
    <default name="height" value="160"/>
    <default name="shadows" value="pcf"/>
    <default name="max_depth" value="2"/>
    <default name="filter" value="pcf"/>
    <default name="taps" value="16"/>
    <default name="pattern" value="poisson"/>
    <default name="radius" value="4"/>
    <default name="resolution" value="512"/>
    <default name="light_radius" value="0.05"/>
    <default name="bias" value="0.5"/>
    <default name="slope_bias" value="1"/>
    <default name="blocker_taps" value="16"/>
    <default name="max_radius" value="32"/>
    <default name="receiver_plane" value="true"/>
    <default name="tsd_profile" value="skin"/>
    <default name="tsd_sigma" value="0.01"/>
    <default name="tsd_resolution" value="512"/>
    <default name="tsd_seams" value="dilate"/>
    <default name="mm_per_unit" value="100"/>
    <default name="tsd_stretch" value="true"/>
    <default name="camera_origin" value="0.4, -0.75, 0.85"/>
    <default name="light_origin" value="1.2, -0.45, 0.6"/>
    <default name="light_target" value="0.2, 0.0, 0.0"/>
    <default name="intensity" value="5"/>
    <!-- the disc's radiance: intensity / (pi light_radius^2); set it with light_radius -->
    <default name="disc_radiance" value="636.61977"/>
    <default name="level" value="3"/>

    <include filename="data/soft_shadows_$shadows.xml"/>

    <sensor type="perspective" id="camera">
        <float name="fov" value="40"/>
        <string name="fov_axis" value="x"/>
        <transform name="to_world">
            <lookat origin="$camera_origin" target="0.32, 0.06, 0.04" up="0, 0, 1"/>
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

    <medium type="homogeneous" id="skin_medium">
        <volume type="constvolume" name="sigma_t">
            <rgb name="value" value="0.772, 1.05, 1.49"/>
        </volume>
        <rgb name="albedo" value="0.95855, 0.83810, 0.67785"/>
        <float name="scale" value="$mm_per_unit"/>
    </medium>

    <shape type="catmullclark" id="arm">
        <string name="filename" value="data/soft_shadows_arm.obj"/>
        <string name="mode" value="uniform"/>
        <integer name="level" value="$level"/>
        <ref id="skin"/>
        <ref name="interior" id="skin_medium"/>
    </shape>

    <shape type="rectangle" id="ground">
        <transform name="to_world">
            <scale value="1.5"/>
            <translate x="0.3" y="0.3" z="-0.056"/>
        </transform>
        <bsdf type="diffuse">
            <texture type="checkerboard" name="reflectance">
                <rgb name="color0" value="0.50, 0.50, 0.52"/>
                <rgb name="color1" value="0.42, 0.42, 0.44"/>
                <transform name="to_uv">
                    <scale x="12" y="12"/>
                </transform>
            </texture>
        </bsdf>
    </shape>
</scene>
