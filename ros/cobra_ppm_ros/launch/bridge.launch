<launch>
  <!-- The COBRA-PPM bridge: roslaunch cobra_ppm_ros bridge.launch url:=http://10.0.0.5:8000 -->
  <arg name="url" default="http://127.0.0.1:8000" doc="REST base URL of the service"/>
  <arg name="grpc_target" default="" doc="host:port of the gRPC service; used instead of url when set"/>
  <arg name="api_key" default="$(optenv COBRA_API_KEY)" doc="API key (default: $COBRA_API_KEY)"/>
  <arg name="timeout" default="30.0" doc="deadline of each query, s"/>
  <arg name="table_frame" default="table" doc="the frame the service reasons in (table top at z = 0)"/>
  <arg name="node_name" default="bridge"/>

  <node pkg="cobra_ppm_ros" type="bridge" name="$(arg node_name)" output="screen" required="true">
    <param name="url" value="$(arg url)"/>
    <param name="grpc_target" value="$(arg grpc_target)"/>
    <param name="api_key" value="$(arg api_key)"/>
    <param name="timeout" value="$(arg timeout)"/>
    <param name="max_attempts" value="3"/>
    <param name="table_frame" value="$(arg table_frame)"/>
    <param name="tf_timeout" value="1.0"/>
    <param name="feedback_rate" value="5.0"/>
  </node>
</launch>
