// fullscreen.vert -- one triangle covering the viewport (fourtex's deferred texturing pass).
// No vertex attributes: draw 3 vertices with an empty vertex array.

void main()
{
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(2.0 * p - 1.0, 0.0, 1.0);
}
